"""The PCC dynamics compiled with numba (nopython, cached on disk): ``CompiledPccDynamics``.

For a ``PccModel``'s chain of full joints (rotations about x and y, translations along z; eq.
3.1-3.4) it computes, in spatial vectors about the base origin:
- the mass matrix M(q) by the composite-rigid-body algorithm (eq. 3.10-3.13's M);
- the bias C(q, qd) qd + G(q) by the recursive Newton-Euler algorithm, Algorithm 1 in
  spatial form (eq. 3.38-3.48 with qdd = 0 and the base accelerating at -g);
- qdd = M^-1 (tau - K (q - q_rest) - D qd - C qd - G) by a Cholesky solve (eq. 3.32),
both in full coordinates and projected onto q (q_full = B q + b0). ``PccPlant`` uses it for
float (docs/performance.md); the MultibodyPlant path stays for AutoDiffXd and Expression.
tests/pcc/test_compiled.py checks it against MultibodyPlant and the model's own Algorithm 1."""

import numpy as np
from numba import njit

from continuum_drake.pcc.model import ROT_X, ROT_Y, SLIDE, PccModel


@njit(cache=True)
def _mass_and_bias_into(ints, floats, q, qd, M, h):
    """M(q) (nq, nq) and h = C(q, qd) qd + G(q) (nq) into M and h; scratch-free scalar loops.

    Full joint f is q[index[f]] * weight[f] + b0[f] (index -1: the constant b0[f])."""
    kind, index, weight, b0, body_joint, body_mass, body_offset, body_inertia, gravity = _unpack(
        ints, floats
    )[:9]
    F, nb, n = kind.shape[0], body_joint.shape[0], q.shape[0]
    S = np.empty((F, 6))  # each joint's motion axis [axis; origin x axis] (world, about 0)
    V = np.empty((F, 6))  # the velocity of the body after each joint
    A = np.empty((F, 6))  # its bias acceleration (qdd = 0); the base's is [0; -g]
    body_I = np.zeros((nb, 6, 6))  # each body's spatial inertia about the base origin
    R = np.eye(3)
    o = np.zeros(3)
    v = np.zeros(6)
    a = np.zeros(6)
    a[3], a[4], a[5] = -gravity[0], -gravity[1], -gravity[2]
    b = 0
    for f in range(F):
        k = kind[f]
        i = index[f]
        x = b0[f] + (weight[f] * q[i] if i >= 0 else 0.0)
        xd = weight[f] * qd[i] if i >= 0 else 0.0
        if k == SLIDE:
            e0, e1, e2 = R[0, 2], R[1, 2], R[2, 2]
            S[f, 0], S[f, 1], S[f, 2] = 0.0, 0.0, 0.0
            S[f, 3], S[f, 4], S[f, 5] = e0, e1, e2
        else:
            col = 0 if k == ROT_X else 1
            e0, e1, e2 = R[0, col], R[1, col], R[2, col]
            S[f, 0], S[f, 1], S[f, 2] = e0, e1, e2
            S[f, 3] = o[1] * e2 - o[2] * e1
            S[f, 4] = o[2] * e0 - o[0] * e2
            S[f, 5] = o[0] * e1 - o[1] * e0
        # a += (v x_m s) xd, then v += s xd (v x_m s = [w x s_w; u x s_w + w x s_u])
        w0, w1, w2, u0, u1, u2 = v[0], v[1], v[2], v[3], v[4], v[5]
        s0, s1, s2, s3, s4, s5 = S[f, 0], S[f, 1], S[f, 2], S[f, 3], S[f, 4], S[f, 5]
        a[0] += (w1 * s2 - w2 * s1) * xd
        a[1] += (w2 * s0 - w0 * s2) * xd
        a[2] += (w0 * s1 - w1 * s0) * xd
        a[3] += (u1 * s2 - u2 * s1 + w1 * s5 - w2 * s4) * xd
        a[4] += (u2 * s0 - u0 * s2 + w2 * s3 - w0 * s5) * xd
        a[5] += (u0 * s1 - u1 * s0 + w0 * s4 - w1 * s3) * xd
        for r in range(6):
            v[r] += S[f, r] * xd
            V[f, r] = v[r]
            A[f, r] = a[r]
        if k == SLIDE:
            o[0] += e0 * x
            o[1] += e1 * x
            o[2] += e2 * x
        else:
            c, sn = np.cos(x), np.sin(x)
            if k == ROT_X:  # R <- R Rx: columns 1, 2 turn
                for r in range(3):
                    y, z = R[r, 1], R[r, 2]
                    R[r, 1], R[r, 2] = c * y + sn * z, -sn * y + c * z
            else:  # R <- R Ry: columns 0, 2 turn
                for r in range(3):
                    y, z = R[r, 0], R[r, 2]
                    R[r, 0], R[r, 2] = c * y - sn * z, sn * y + c * z
        while b < nb and body_joint[b] == f:
            m = body_mass[b]
            cx, cy, cz = (
                o[0] - R[0, 2] * body_offset[b],
                o[1] - R[1, 2] * body_offset[b],
                o[2] - R[2, 2] * body_offset[b],
            )
            I = body_I[b]
            for r in range(3):  # R diag(I) R^T - m [c]x [c]x
                for col in range(3):
                    t = 0.0
                    for j in range(3):
                        t += R[r, j] * body_inertia[b, j] * R[col, j]
                    I[r, col] = t
            cc = cx * cx + cy * cy + cz * cz
            com = (cx, cy, cz)
            for r in range(3):
                I[r, r] += m * cc
                for col in range(3):
                    I[r, col] -= m * com[r] * com[col]
            # m [c]x top right, -m [c]x = m [c]x^T bottom left, m 1 bottom right
            I[0, 4], I[0, 5], I[1, 3] = -m * cz, m * cy, m * cz
            I[1, 5], I[2, 3], I[2, 4] = -m * cx, -m * cy, m * cx
            for r in range(3):
                for col in range(3):
                    I[3 + col, r] = I[r, 3 + col]
                I[3 + r, 3 + r] = m
            b += 1
    # Backward: composite inertias and the transmitted forces, tip to base.
    Mf = np.empty((F, F))
    hf = np.empty(F)
    composite = np.zeros((6, 6))
    force = np.zeros(6)
    Iv = np.empty(6)
    column = np.empty(6)
    b = nb - 1
    for f in range(F - 1, -1, -1):
        while b >= 0 and body_joint[b] == f:
            I = body_I[b]
            for r in range(6):
                t = 0.0
                for col in range(6):
                    composite[r, col] += I[r, col]
                    t += I[r, col] * V[f, col]
                Iv[r] = t
            # force += I a + v x_f (I v), v x_f g = [w x g_n + u x g_f; w x g_f]
            w0, w1, w2, u0, u1, u2 = V[f, 0], V[f, 1], V[f, 2], V[f, 3], V[f, 4], V[f, 5]
            g0, g1, g2, g3, g4, g5 = Iv[0], Iv[1], Iv[2], Iv[3], Iv[4], Iv[5]
            force[0] += w1 * g2 - w2 * g1 + u1 * g5 - u2 * g4
            force[1] += w2 * g0 - w0 * g2 + u2 * g3 - u0 * g5
            force[2] += w0 * g1 - w1 * g0 + u0 * g4 - u1 * g3
            force[3] += w1 * g5 - w2 * g4
            force[4] += w2 * g3 - w0 * g5
            force[5] += w0 * g4 - w1 * g3
            for r in range(6):
                t = 0.0
                for col in range(6):
                    t += I[r, col] * A[f, col]
                force[r] += t
            b -= 1
        t = 0.0
        for r in range(6):
            t += S[f, r] * force[r]
        hf[f] = t
        for r in range(6):
            t = 0.0
            for col in range(6):
                t += composite[r, col] * S[f, col]
            column[r] = t
        for i in range(f + 1):
            t = 0.0
            for r in range(6):
                t += S[i, r] * column[r]
            Mf[i, f] = t
    # Projection onto q: M = B^T M_full B, h = B^T h_full (B has one entry per row at most).
    for r in range(n):
        h[r] = 0.0
        for col in range(n):
            M[r, col] = 0.0
    for f in range(F):
        i = index[f]
        if i < 0:
            continue
        h[i] += weight[f] * hf[f]
        for g in range(F):
            j = index[g]
            if j >= 0:
                M[i, j] += weight[f] * weight[g] * (Mf[f, g] if f <= g else Mf[g, f])


@njit(cache=True)
def _cholesky_solve_into(M, rhs, L):
    """rhs <- M^-1 rhs for a symmetric positive definite M (L: scratch); NaN when it is not."""
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            for i in range(n):
                rhs[i] = np.nan
            return
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    for i in range(n):
        for k in range(i):
            rhs[i] -= L[i, k] * rhs[k]
        rhs[i] /= L[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            rhs[i] -= L[k, i] * rhs[k]
        rhs[i] /= L[i, i]


@njit(cache=True)
def _unpack(ints, floats):
    """The chain's constants from the two packed arrays (one array each: a call from Python
    type-checks its arguments one by one)."""
    F, nb, n = ints[0], ints[1], ints[2]
    kind, index, body_joint = ints[3 : 3 + F], ints[3 + F : 3 + 2 * F], ints[3 + 2 * F :]
    o = 0
    weight, b0 = floats[o : o + F], floats[o + F : o + 2 * F]
    o += 2 * F
    mass, offset = floats[o : o + nb], floats[o + nb : o + 2 * nb]
    o += 2 * nb
    inertia = floats[o : o + 3 * nb].reshape((nb, 3))
    o += 3 * nb
    gravity = floats[o : o + 3]
    o += 3
    K, D, rest = floats[o : o + n], floats[o + n : o + 2 * n], floats[o + 2 * n : o + 3 * n]
    return kind, index, weight, b0, body_joint, mass, offset, inertia, gravity, K, D, rest


@njit(cache=True)
def _packed_derivatives(ints, floats, x, tau):
    K, D, rest = _unpack(ints, floats)[9:]
    n = K.shape[0]
    q, qd = x[:n], x[n:]
    M, h, out = np.empty((n, n)), np.empty(n), np.empty(2 * n)
    _mass_and_bias_into(ints, floats, q, qd, M, h)
    qdd = out[n:]
    for i in range(n):
        out[i] = qd[i]
        qdd[i] = tau[i] - K[i] * (q[i] - rest[i]) - D[i] * qd[i] - h[i]
    _cholesky_solve_into(M, qdd, np.zeros((n, n)))
    return out


@njit(cache=True)
def _packed_mass_and_bias(ints, floats, q, qd):
    n = q.shape[0]
    M, h = np.empty((n, n)), np.empty(n)
    _mass_and_bias_into(ints, floats, q, qd, M, h)
    return M, h


@njit(cache=True)
def _packed_implicit_steps(ints, floats, x, tau, h, max_rotation, max_substeps):
    """``PccPlant``'s discrete update: semi-implicit Euler steps of h [s] in all, each turning
    a joint by at most ``max_rotation`` (M + dt D + dt^2 K) qd+ = M qd + dt (tau - C qd - G -
    K (q - q_rest)), q+ = q + dt qd+. Returns (x+, substeps), substeps -1 when more than
    ``max_substeps`` are needed or the speed is not finite, -2 when the step's matrix is not
    positive definite (x+ is then the last good state)."""
    K, D, rest = _unpack(ints, floats)[9:]
    n = K.shape[0]
    x = x.copy()
    M, A, L = np.empty((n, n)), np.empty((n, n)), np.zeros((n, n))
    bias, rhs = np.empty(n), np.empty(n)
    done, substeps = 0.0, 0
    while h - done > 1e-12 * h:
        speed = 0.0
        for i in range(n):
            speed = max(speed, abs(x[n + i]))
        substeps += 1
        if substeps > max_substeps or not np.isfinite(speed):
            return x, -1
        dt = min(h - done, max_rotation / speed) if speed > 0 else h - done
        _mass_and_bias_into(ints, floats, x[:n], x[n:], M, bias)
        for i in range(n):
            t = 0.0
            for j in range(n):
                A[i, j] = M[i, j]
                t += M[i, j] * x[n + j]
            A[i, i] += dt * D[i] + dt * dt * K[i]
            rhs[i] = t + dt * (tau[i] - bias[i] - K[i] * (x[i] - rest[i]))
        _cholesky_solve_into(A, rhs, L)
        if not np.isfinite(rhs[0]):
            return x, -2
        for i in range(n):
            x[i] += dt * rhs[i]
            x[n + i] = rhs[i]
        done += dt
    return x, substeps


class CompiledPccDynamics:
    """The compiled dynamics of ``model`` (float only): ``derivatives(x, tau)`` = [qd; qdd] of
    the state x = [q; qd] under the generalized force tau (springs and dampers included), and
    ``mass_and_bias(q, qd)`` = (M, C qd + G). The first use in a process loads the kernels from
    numba's disk cache (compiles them the first time ever)."""

    def __init__(self, model: PccModel) -> None:
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        self.model = model
        B = np.asarray(model.B, dtype=float)
        if np.any(np.count_nonzero(B, axis=1) > 1):
            raise ValueError("every full joint must follow one coordinate of q at most")
        index = np.where(np.any(B != 0, axis=1), np.argmax(B != 0, axis=1), -1)
        weight = np.where(index >= 0, B[np.arange(len(B)), np.maximum(index, 0)], 0.0)
        if np.any(np.diff(model.body_joint) < 0):
            raise ValueError("the model's bodies must be ordered base to tip")
        if not np.all(np.isin(model.full_kind, (ROT_X, ROT_Y, SLIDE))):
            raise ValueError("the model's full joints must be ROT_X, ROT_Y or SLIDE")
        F, nb, n = len(model.full_kind), model.num_bodies, model.nq
        self._ints = np.concatenate([[F, nb, n], model.full_kind, index, model.body_joint]).astype(
            np.int64
        )
        self._floats = np.concatenate(
            [
                weight,
                model.b0,
                model.body_mass,
                model.body_com_offset,
                np.asarray(model.body_inertia, dtype=float).reshape(-1),
                model.gravity,
                model.stiffness,
                model.damping,
                model.rest_q,
            ]
        ).astype(float)

    def _vector(self, name: str, value: np.ndarray, size: int) -> np.ndarray:
        """``value`` as a contiguous float vector of ``size``; its shape is checked (numba
        does not check bounds), its finiteness is the caller's."""
        if (
            type(value) is not np.ndarray
            or value.dtype != np.float64
            or not value.flags.c_contiguous
        ):
            value = np.ascontiguousarray(value, dtype=float)
        if value.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},), got {value.shape}")
        return value

    def derivatives(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """[qd; qdd] [rad/s, m/s; rad/s^2, m/s^2]; NaN entries if M(q) is not positive
        definite (the caller checks finiteness)."""
        n = self.model.nq
        x, tau = self._vector("x", x, 2 * n), self._vector("tau", tau, n)
        return _packed_derivatives(self._ints, self._floats, x, tau)

    def implicit_steps(
        self, x: np.ndarray, tau: np.ndarray, h: float, max_rotation: float, max_substeps: int
    ) -> tuple[np.ndarray, int]:
        """``PccPlant``'s discrete update of x = [q; qd] over h [s] under tau, in substeps of at
        most ``max_rotation`` [rad or m]: (x+, substeps); substeps -1: diverged (more than
        ``max_substeps``), -2: a step's matrix is not positive definite."""
        n = self.model.nq
        x, tau = self._vector("x", x, 2 * n), self._vector("tau", tau, n)
        return _packed_implicit_steps(
            self._ints, self._floats, x, tau, float(h), float(max_rotation), int(max_substeps)
        )

    def mass_and_bias(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M(q), C(q, qd) qd + G(q)) [kg m^2 ...; N m, N]; springs and dampers excluded."""
        n = self.model.nq
        q, qd = self._vector("q", q, n), self._vector("qd", qd, n)
        return _packed_mass_and_bias(self._ints, self._floats, q, qd)


def compile_kernels() -> float:
    """Compile (or load from the disk cache) every kernel for a small model; returns the
    seconds it took. ``make``'s install step runs it (``python -m continuum_drake.pcc.compiled``)
    so that no run pays the compilation."""
    import time

    from continuum_drake.params import OCTARM

    start = time.perf_counter()
    dynamics = CompiledPccDynamics(PccModel(OCTARM[:1], 1))
    n = dynamics.model.nq
    x, tau = np.zeros(2 * n), np.zeros(n)
    dynamics.derivatives(x, tau)
    dynamics.mass_and_bias(x[:n], x[n:])
    dynamics.implicit_steps(x, tau, 1e-3, 0.05, 10)
    return time.perf_counter() - start


__all__ = ["CompiledPccDynamics", "compile_kernels"]

if __name__ == "__main__":
    print(f"continuum_drake.pcc.compiled: kernels ready in {compile_kernels():.1f} s")
