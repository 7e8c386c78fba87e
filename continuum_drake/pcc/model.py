"""Piece-wise constant-curvature (PCC) rigid-link dynamics (Ch. 3.1-3.2).

``PccModel`` holds the dissertation's algorithms (Euler-Lagrange eq. 3.8-3.31 and the
recursive Newton-Euler Algorithm 1, eq. 3.32-3.48) as scalar-generic functions;
``PccPlant`` (``continuum_drake.pcc.plant``) is the Drake LeafSystem built from it.

Geometry. Each section is split into ``segments_per_section`` rigid cylinders of equal
length. Segment j has a u joint (rotation about its base frame's x axis), then a v joint
(about the rotated y axis), then a translation along the new z axis by the segment length
(eq. 3.1-3.4, H = H_u H_v H_s). The segment's cylinder (eq. 3.9: mass m/n, radius r, height
l0 = L/n) has its centre of mass l0/2 behind the segment's tip: the middle of the segment at
its rest length. In an extensible section the segment length is s/n, s the section's arc
length, and the cylinder rides with the tip (its centre of mass stays l0/2 behind it).

Gravity. ``gravity`` is the gravitational acceleration in the base frame, the way a dropped
mass falls; the straight backbone lies along the base's +z. The dissertation's Ch. 3
experiments hang the robot (eq. 3.51: potential energy grows with bending), which is
``gravity=(0, 0, 9.81)``, the default here; Algorithm 1's base acceleration is then
-gravity.

Joint placement. ``joint_placement="base"`` is the dissertation's chain above: each segment's
(u, v) joint at the segment's base. It converges to a continuous rod only at first order in the
segment count. ``"midpoint"`` puts the same joints at the segments' midpoints: segment j is a
translation l_j/2, the (u, v) joint, a translation l_j/2, and its mass is two half-cylinders
(m/2n, length l0/2 each), one on either side of the joint, each l0/4 behind the end of its
translation (so an extensible section's halves ride with the joint and with the segment's end).
The first half is fixed to the base (moved only by an extensible section's arc length) and the
last ends at the tip: a second-order approximation of the rod (docs/rod_theory.md). The
coordinates, the section bends (the summed joint angles) and the tip orientation mean the same
for both placements.

Stiffness and damping scaling. Table 3.1 gives per-joint values for the two-segment model.
A section's n joints act in series, so for n segments each joint gets k n / 2 and b n / 2:
the section keeps the stiffness (and damping) of Table 3.1's two-joint section.
(n = 1, the chord model of 3.1.1, has k / 2 per joint.)

Coordinates. Non-extensible: q = [u_1, v_1, u_2, v_2, ...] (eq. 3.7), one (u, v) pair per
segment, base to tip. Extensible: each section's joint angles are followed by its arc
length s_i [m]. Internally every segment also has a "full" translation coordinate, its
length l_j (base placement; midpoint: two half lengths, before and after the joint);
q_full = B q + b0 maps the shared coordinates onto the full chain.
"""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from continuum_drake._scalar import Scalar, ScalarVector
from continuum_drake.linalg import cross, is_float_array, rot_x, rot_y, skew, solve_spd
from continuum_drake.params import HANGING, SectionParams
from continuum_drake.validation import is_number, require_bool, require_int, require_vector

MAX_MAGNITUDE = 1e8
"""Largest |entry| of a float coordinate, rate, acceleration or force vector the methods accept
(rad, m, per second, N m or N): far beyond any physical state, and small enough that every
result stays finite (the products of the dynamics would overflow for entries near 1e100)."""

JOINT_PLACEMENTS = ("base", "midpoint")
"""Where each segment's (u, v) joint sits: at its base (the dissertation's chain, eq. 3.1-3.4)
or at its midpoint (second order in the segment count)."""

ROT_X, ROT_Y, SLIDE = 0, 1, 2
"""The kinds of full joint in ``PccModel.full_kind``: rotation about x, about y, translation along
z."""

MAX_SEGMENTS = 1000
"""Most rigid segments (sections x segments_per_section) a ``PccModel`` may have: its dense
per-segment matrices grow with the square of the count."""

_EX = np.array([1.0, 0.0, 0.0])
_EY = np.array([0.0, 1.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])


class PccModel:
    """The PCC rigid-link model of a multi-section continuum robot.

    Args:
        sections: sequence of ``SectionParams``, base to tip.
        segments_per_section: rigid segments per section (1: chord model of 3.1.1;
            2: the dissertation's piece-wise model; more: finer chains).
        extensible: add one arc-length coordinate per section (needs s_min/s_max and
            k_s, b_s in every section's parameters).
        gravity: gravitational acceleration in the base frame [m/s^2]; default hanging.
        joint_placement: ``"base"`` (the dissertation's chain, default) or ``"midpoint"``
            (joints at the segments' midpoints, second order; see the module docstring).

    Arguments are validated (``ValueError`` naming the argument): ``segments_per_section`` an
    integer (not a float such as 2.5) with at most ``MAX_SEGMENTS`` segments in all,
    ``extensible`` a bool (not a string such as "no"), ``gravity`` 3 finite numbers. The methods
    take vectors of exactly ``nq`` finite real values (float, or AutoDiffXd / Expression object
    arrays), float entries within +-``MAX_MAGNITUDE``; their results are then finite.
    """

    def __init__(
        self,
        sections,
        segments_per_section=2,
        extensible=False,
        gravity=HANGING,
        joint_placement="base",
    ):
        if isinstance(sections, (SectionParams, str, bytes, dict)) or not hasattr(
            sections, "__iter__"
        ):
            raise ValueError(
                f"sections must be a non-empty sequence of SectionParams, got {sections!r:.100}"
            )
        sections = tuple(sections)
        if not sections or not all(isinstance(s, SectionParams) for s in sections):
            raise ValueError("sections must be a non-empty sequence of SectionParams")
        if len(sections) > MAX_SEGMENTS:
            raise ValueError(
                f"sections must hold at most {MAX_SEGMENTS} sections, got {len(sections)}"
            )
        require_int(
            "segments_per_section", segments_per_section, 1, max(1, MAX_SEGMENTS // len(sections))
        )
        require_bool("extensible", extensible)
        gravity = require_vector("gravity", gravity, 3, accepted="a finite 3-vector [m/s^2]")
        if not isinstance(joint_placement, str) or joint_placement not in JOINT_PLACEMENTS:
            raise ValueError(
                f"joint_placement must be one of {JOINT_PLACEMENTS}, got {joint_placement!r:.100}"
            )
        self.joint_placement = joint_placement
        if extensible:
            for i, s in enumerate(sections):
                if not s.extensible:
                    raise ValueError(f"extensible=True needs s_min/s_max in sections[{i}]")
        self.sections = sections
        self.segments_per_section = n = int(segments_per_section)
        self.extensible = bool(extensible)
        self.gravity = gravity
        self.num_sections = N = len(sections)
        self.num_segments = S = N * n
        per_section = 2 * n + (1 if extensible else 0)
        self.nq = N * per_section

        # Per-segment physical constants.
        self.segment_section = np.repeat(np.arange(N), n)
        self.segment_mass = np.array([s.mass / n for s in sections for _ in range(n)])
        self.segment_rest_length = np.array([s.length / n for s in sections for _ in range(n)])
        self.segment_radius = np.array([s.radius for s in sections for _ in range(n)])
        # Eq. 3.9 about the centre of mass: solid cylinder of the segment's own length.
        m, r, h = self.segment_mass, self.segment_radius, self.segment_rest_length
        transverse = m * (3 * r**2 + h**2) / 12.0
        self.segment_inertia = np.stack([transverse, transverse, m * r**2 / 2.0], axis=1)

        # Index maps and per-coordinate stiffness, damping and rest values.
        self.u_index = np.zeros(S, dtype=int)
        self.v_index = np.zeros(S, dtype=int)
        self.s_index = np.full(N, -1, dtype=int)
        stiffness = np.zeros(self.nq)
        damping = np.zeros(self.nq)
        rest = np.zeros(self.nq)
        for i, sec in enumerate(sections):
            start = i * per_section
            for k in range(n):
                j = i * n + k
                self.u_index[j] = start + 2 * k
                self.v_index[j] = start + 2 * k + 1
                stiffness[[start + 2 * k, start + 2 * k + 1]] = [
                    sec.k_u * n / 2.0,
                    sec.k_v * n / 2.0,
                ]
                damping[[start + 2 * k, start + 2 * k + 1]] = [sec.b_u * n / 2.0, sec.b_v * n / 2.0]
            if extensible:
                self.s_index[i] = start + 2 * n
                stiffness[start + 2 * n] = sec.k_s
                damping[start + 2 * n] = sec.b_s
                rest[start + 2 * n] = sec.length
        self.stiffness = stiffness
        self.damping = damping
        self.rest_q = rest

        # Full joints, base to tip: per segment (u, v, l) at the base, or (l/2, u, v, l/2) at the
        # midpoint; q_full = B q + b0. Bodies ride on the frame after a full joint, their centre
        # of mass ``body_com_offset`` behind its origin along its z axis.
        midpoint = joint_placement == "midpoint"
        kinds = [SLIDE, ROT_X, ROT_Y, SLIDE] if midpoint else [ROT_X, ROT_Y, SLIDE]
        per_segment = len(kinds)
        F = per_segment * S
        B = np.zeros((F, self.nq))
        b0 = np.zeros(F)
        full_rest = np.zeros(F)
        body_joint, body_mass, body_offset, body_length, body_segment = [], [], [], [], []
        self.segment_end_joint = np.zeros(S, dtype=int)
        """Index of the full joint whose frame is each segment's end (eq. 3.4's tip frame)."""
        for j in range(S):
            first = per_segment * j
            slides = [first, first + 3] if midpoint else [first + 2]
            B[first + kinds.index(ROT_X), self.u_index[j]] = 1.0
            B[first + kinds.index(ROT_Y), self.v_index[j]] = 1.0
            for f in slides:
                full_rest[f] = self.segment_rest_length[j] / len(slides)
                if extensible:
                    B[f, self.s_index[self.segment_section[j]]] = 1.0 / (n * len(slides))
                else:
                    b0[f] = full_rest[f]
                body_joint.append(f)
                body_mass.append(self.segment_mass[j] / len(slides))
                body_length.append(full_rest[f])
                body_offset.append(full_rest[f] / 2.0)
                body_segment.append(j)
            self.segment_end_joint[j] = first + per_segment - 1
        self.B = B
        self.b0 = b0
        self.full_kind = np.array(kinds * S)
        """Kind of every full joint: 0 rotation about x (u), 1 about y (v), 2 translation along
        z."""
        self.full_rest_length = full_rest
        """Rest value of every full translation [m] (l0, or l0/2 at the midpoint); 0 for
        rotations."""
        self.body_joint = np.array(body_joint)
        """Full joint after which each rigid body rides, base to tip (one per segment at the base,
        two half-cylinders per segment at the midpoint)."""
        self.body_mass = np.array(body_mass)
        self.body_length = np.array(body_length)
        """Rest length of each body's cylinder [m]; it ends at the frame it rides on."""
        self.body_com_offset = np.array(body_offset)
        self.body_segment = np.array(body_segment)
        self.body_radius = self.segment_radius[self.body_segment]
        m, r, h = self.body_mass, self.body_radius, self.body_length
        transverse = m * (3 * r**2 + h**2) / 12.0
        self.body_inertia = np.stack([transverse, transverse, m * r**2 / 2.0], axis=1)
        """Principal inertias about each body's centre of mass [kg m^2] (eq. 3.9's cylinder)."""
        self.num_bodies = len(body_joint)
        # section_bends and tendon_lengths are affine in q: rows = bend_map q + bend_offset.
        width = 3 if extensible else 2
        bend_map = np.zeros((N * width, self.nq))
        for j in range(S):
            i = self.segment_section[j]
            bend_map[i * width, self.u_index[j]] = 1.0
            bend_map[i * width + 1, self.v_index[j]] = 1.0
        tendon_map = np.zeros((3 * N, self.nq))
        tendon_offset = np.zeros(3 * N)
        from continuum_drake.kinematics import tendon_jacobian

        for i, sec in enumerate(sections):
            J = tendon_jacobian(sec.d)
            rows = slice(3 * i, 3 * i + 3)
            if extensible:
                bend_map[i * width + 2, self.s_index[i]] = 1.0
                tendon_map[rows] = J @ bend_map[i * width : i * width + 3]
            else:
                tendon_map[rows] = J[:, :2] @ bend_map[i * width : i * width + 2]
                tendon_offset[rows] = J[:, 2] * sec.length
        self._bend_map = bend_map
        self._tendon_map = tendon_map
        self._tendon_offset = tendon_offset
        self._active_full = np.flatnonzero(np.any(B != 0, axis=1))
        # Joint-type masks over the full coordinates; body b is moved by full joints
        # <= body_joint[b].
        f = np.arange(F)
        self._is_revolute = (self.full_kind != SLIDE).astype(float)
        self._is_prismatic = (self.full_kind == SLIDE).astype(float)
        self._moves_body = (f[None, :] <= self.body_joint[:, None]).astype(float)  # (num_bodies, F)

    # ------------------------------------------------------------------ helpers
    def default_q(self) -> np.ndarray:
        """Straight configuration (extensible sections at their rest length)."""
        return self.rest_q.copy()

    def _check(self, name, x):
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self.nq,):
            peak = np.abs(x).max() if self.nq else 0.0
            if peak <= MAX_MAGNITUDE:  # the common case, in one reduction (NaN compares False)
                return x
        try:
            x = np.asarray(x)
        except ValueError:  # ragged nesting
            raise ValueError(f"{name} must have shape ({self.nq},), got {x!r:.100}") from None
        if x.shape != (self.nq,):
            raise ValueError(f"{name} must have shape ({self.nq},), got {x.shape}")
        if x.dtype == object:
            numbers_only = True
            for xi in x:
                if isinstance(xi, (AutoDiffXd, Expression, Variable)):
                    numbers_only = False
                elif not is_number(xi):  # None, a string, a bool, NaN, an int beyond float range
                    raise ValueError(
                        f"{name} must hold finite real numbers (float, AutoDiffXd or Expression), "
                        f"got {x!r:.100}"
                    )
            if numbers_only:
                x = x.astype(float)
        elif x.dtype.kind not in "iuf":
            raise ValueError(f"{name} must hold real numbers, got dtype {x.dtype}: {x!r:.100}")
        if is_float_array(x):
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{name} must be finite, got {x}")
            if np.any(np.abs(x) > MAX_MAGNITUDE):
                raise ValueError(f"{name} must have entries within +-{MAX_MAGNITUDE:g}, got {x}")
        return x

    def full_coordinates(self, q: ScalarVector) -> np.ndarray:
        """q_full = B q + b0: (u_j, v_j, l_j) for every segment."""
        q = self._check("q", q)
        return self.B @ q + self.b0

    def _chain(self, q):
        """World (base-frame) kinematics of the full chain.

        Returns dict with R (F, 3, 3) and origin (F, 3): the frame after every full joint;
        axes (F, 3) and origins (F, 3) of the full joints; com (num_bodies, 3).
        """
        qf = self.full_coordinates(q)
        R = np.eye(3)
        o = np.zeros(3)
        Rs, frames, axes, origins = [], [], [], []
        for f, kind in enumerate(self.full_kind):
            origins.append(o)
            if kind == ROT_X:
                axes.append(R[:, 0])
                R = R @ rot_x(qf[f])
            elif kind == ROT_Y:
                axes.append(R[:, 1])
                R = R @ rot_y(qf[f])
            else:
                axes.append(R[:, 2])
                o = o + R[:, 2] * qf[f]
            Rs.append(R)
            frames.append(o)
        Rs, frames = np.array(Rs), np.array(frames)
        bj = self.body_joint
        return {
            "R": Rs,
            "origin": frames,
            "body_R": Rs[bj],
            "com": frames[bj] - Rs[bj][:, :, 2] * self.body_com_offset[:, None],
            "axes": np.array(axes),
            "origins": np.array(origins),
        }

    def _body_jacobians(self, chain, b):
        """Full-coordinate Jacobians (F, 3) of body b's COM velocity and angular velocity."""
        mask = self._moves_body[b]
        rev = mask * self._is_revolute
        pri = mask * self._is_prismatic
        E, O = chain["axes"], chain["origins"]
        Jv = rev[:, None] * cross(E, chain["com"][b] - O) + pri[:, None] * E
        Jw = rev[:, None] * E
        return Jv, Jw

    def _world_inertia(self, chain, b):
        R = chain["body_R"][b]
        return (R * self.body_inertia[b]) @ R.T

    # ------------------------------------------------------------------ kinematics
    @staticmethod
    def _transforms(Rs, ps):
        return [
            np.vstack([np.hstack([R, p.reshape(3, 1)]), np.array([[0.0, 0.0, 0.0, 1.0]])])
            for R, p in zip(Rs, ps)
        ]

    def segment_transforms(self, q: ScalarVector) -> list[np.ndarray]:
        """Base -> segment-tip 4x4 transforms, base to tip (eq. 3.4 composed): each segment's end
        frame, z along the backbone there (at the midpoint placement, after the segment's joint)."""
        c = self._chain(q)
        e = self.segment_end_joint
        return self._transforms(c["R"][e], c["origin"][e])

    def body_transforms(self, q: ScalarVector) -> list[np.ndarray]:
        """Base -> body 4x4 transforms of every rigid body, base to tip: body b's cylinder of
        length ``body_length[b]`` and radius ``body_radius[b]`` ends at its frame's origin and
        lies along -z from there (``segment_transforms`` at the base placement; two half
        segments per segment at the midpoint)."""
        c = self._chain(q)
        bj = self.body_joint
        return self._transforms(c["R"][bj], c["origin"][bj])

    def backbone_points(self, q: ScalarVector) -> np.ndarray:
        """(S + 1, 3) base origin and segment tip positions [m], base to tip."""
        c = self._chain(q)
        return np.vstack([np.zeros((1, 3)), c["origin"][self.segment_end_joint]])

    def joint_positions(self, q: ScalarVector) -> np.ndarray:
        """(S, 3) positions of every segment's (u, v) joint [m], base to tip: the segment's base
        at the base placement, its midpoint at the midpoint placement."""
        c = self._chain(q)
        return c["origins"][self.full_kind == ROT_X]

    def tip_position(self, q: ScalarVector) -> np.ndarray:
        """Position of the last segment's tip [m]."""
        return self._chain(q)["origin"][-1]

    def section_bends(self, q: ScalarVector) -> np.ndarray:
        """Per section the summed (u, v) of its joints, and s when extensible: (N, 2) or (N, 3)."""
        q = self._check("q", q)
        return (self._bend_map @ q).reshape(self.num_sections, -1)

    def constant_curvature(self, bends: np.ndarray) -> np.ndarray:
        """q of section bends (N, 2) U, V [rad], or (N, 3) with s [m] for an extensible model,
        each section's bend spread evenly over its joints (eq. 2.13-2.14); an extensible model
        given (N, 2) keeps its rest lengths."""
        bends = np.asarray(bends, dtype=float).reshape(self.num_sections, -1)
        q = self.default_q()
        n = self.segments_per_section
        for j in range(self.num_segments):
            i = self.segment_section[j]
            q[self.u_index[j]] = bends[i, 0] / n
            q[self.v_index[j]] = bends[i, 1] / n
        if self.extensible and bends.shape[1] == 3:
            q[self.s_index] = bends[:, 2]
        return q

    @property
    def bend_map(self) -> np.ndarray:
        """(N x 2 or N x 3, nq) d section_bends / d q (a copy): each section's U, V the sum of
        its joints' u, v (and s its arc length); its transpose puts a section moment on every
        joint of the section."""
        return self._bend_map.copy()

    def section_arc_lengths(self, q: ScalarVector) -> np.ndarray:
        """Arc length of every section [m]: s_i when extensible, else its fixed length."""
        if self.extensible:
            q = self._check("q", q)
            return np.array([q[k] for k in self.s_index])
        return np.array([sec.length for sec in self.sections])

    def tendon_lengths(self, q: ScalarVector) -> np.ndarray:
        """(3N,) tendon (muscle) lengths [m], 3 per section from eq. 2.6-2.8 with the section's d.

        Uses each section's summed (u, v) and its arc length (affine in q).
        """
        q = self._check("q", q)
        return self._tendon_map @ q + self._tendon_offset

    @property
    def tendon_map(self) -> np.ndarray:
        """(3N, nq) d tendon_lengths / d q (a copy): tendon_lengths(q) = tendon_map @ q + offset."""
        return self._tendon_map.copy()

    def check_coordinates(self, name: str, x: ScalarVector) -> np.ndarray:
        """x as an array of nq finite values; ``ValueError`` naming ``name`` otherwise."""
        return self._check(name, x)

    # ------------------------------------------------------------------ Euler-Lagrange
    def mass_matrix(self, q: ScalarVector) -> np.ndarray:
        """M(q), eq. 3.10-3.13: sum_j J_j^T diag(m_j I3, I_j) J_j, projected by B."""
        c = self._chain(q)
        M = 0.0
        for b in range(self.num_bodies):
            Jv, Jw = self._body_jacobians(c, b)
            M = M + self.body_mass[b] * (Jv @ Jv.T) + Jw @ self._world_inertia(c, b) @ Jw.T
        return self.B.T @ M @ self.B

    def mass_matrix_derivatives(self, q: ScalarVector) -> np.ndarray:
        """dM/dq as an (nq, nq, nq) array D with D[k] = dM/dq_k (analytic)."""
        c = self._chain(q)
        E, O = c["axes"], c["origins"]
        nf = E.shape[0]
        rev, pri = self._is_revolute, self._is_prismatic
        f = np.arange(nf)
        jac = [self._body_jacobians(c, b) for b in range(self.num_bodies)]
        inertia = [self._world_inertia(c, b) for b in range(self.num_bodies)]
        dM_full = {}
        for g in self._active_full:
            e_g, o_g = E[g], O[g]
            later = (f > g).astype(float)[:, None]
            # d(axis_f)/dq_g: joint g rotates every later axis (prismatic g rotates nothing).
            dE = later * cross(e_g, E) if rev[g] else 0.0 * E
            # d(origin_f)/dq_g: g moves (or turns about o_g) the origins of later joints.
            dO = later * (cross(e_g, O - o_g) if rev[g] else np.tile(e_g, (nf, 1)))
            total = 0.0
            for b in range(self.num_bodies):
                mask = self._moves_body[b]
                if not mask[g]:
                    dc = 0.0 * e_g
                    dI = 0.0 * inertia[b]
                elif rev[g]:
                    dc = cross(e_g, c["com"][b] - o_g)
                    K = skew(e_g)
                    dI = K @ inertia[b] - inertia[b] @ K
                else:
                    dc = e_g
                    dI = 0.0 * inertia[b]
                rmask = (mask * rev)[:, None]
                pmask = (mask * pri)[:, None]
                Jv, Jw = jac[b]
                dJv = rmask * (cross(dE, c["com"][b] - O) + cross(E, dc - dO)) + pmask * dE
                dJw = rmask * dE
                m = self.body_mass[b]
                total = (
                    total
                    + m * (dJv @ Jv.T + Jv @ dJv.T)
                    + dJw @ inertia[b] @ Jw.T
                    + Jw @ dI @ Jw.T
                    + Jw @ inertia[b] @ dJw.T
                )
            dM_full[g] = total
        D = []
        for k in range(self.nq):
            acc = 0.0
            for g in self._active_full:
                if self.B[g, k] != 0.0:
                    acc = acc + self.B[g, k] * (self.B.T @ dM_full[g] @ self.B)
            D.append(acc)
        return np.array(D)

    def coriolis_matrix(self, q: ScalarVector, qd: ScalarVector) -> np.ndarray:
        """C(q, qd) by Christoffel symbols, eq. 3.18-3.19 (dM/dt - 2C is skew, eq. 3.20)."""
        qd = self._check("qd", qd)
        D = self.mass_matrix_derivatives(q)  # D[i, k, j] = d m_kj / d q_i
        term1 = np.tensordot(qd, D, axes=(0, 0))  # sum_i dm_kj/dq_i qd_i
        term2 = np.tensordot(D, qd, axes=(2, 0)).T  # sum_i dm_ki/dq_j qd_i -> [k, j]
        term3 = np.tensordot(D, qd, axes=(1, 0))  # sum_i dm_ij/dq_k qd_i -> [k, j]
        return 0.5 * (term1 + term2 - term3)

    def gravity_forces(self, q: ScalarVector) -> np.ndarray:
        """G(q) = dP_g/dq, eq. 3.21 and 3.29 [N m or N]."""
        c = self._chain(q)
        G = 0.0
        for b in range(self.num_bodies):
            Jv, _ = self._body_jacobians(c, b)
            G = G - self.body_mass[b] * (Jv @ self.gravity)
        return self.B.T @ G

    def elastic_forces(self, q: ScalarVector) -> np.ndarray:
        """E(q) = K (q - q_rest), eq. 3.22 and 3.30 (axial springs about each rest length)."""
        q = self._check("q", q)
        return self.stiffness * (q - self.rest_q)

    def damping_forces(self, qd: ScalarVector) -> np.ndarray:
        """R(qd) = D qd, eq. 3.23 and 3.31 (Rayleigh dissipation)."""
        qd = self._check("qd", qd)
        return self.damping * qd

    def kinetic_energy(self, q: ScalarVector, qd: ScalarVector) -> Scalar:
        """K = qd^T M(q) qd / 2, eq. 3.10 [J]."""
        qd = self._check("qd", qd)
        return 0.5 * qd @ self.mass_matrix(q) @ qd

    def potential_energy(self, q: ScalarVector) -> Scalar:
        """P_g + P_e, eq. 3.21-3.22 [J]; P_g = -sum m_j gravity . com_j (zero at the base)."""
        c = self._chain(q)
        q = np.asarray(q)
        Pg = -sum(self.body_mass[b] * (c["com"][b] @ self.gravity) for b in range(self.num_bodies))
        dq = q - self.rest_q
        return Pg + 0.5 * dq @ (self.stiffness * dq)

    # ------------------------------------------------------------------ Newton-Euler
    def inverse_dynamics(self, q: ScalarVector, qd: ScalarVector, qdd: ScalarVector) -> np.ndarray:
        """tau = M qdd + C qd + G + E + R by the recursive Newton-Euler Algorithm 1.

        Forward recursion (eq. 3.38-3.45) in each link's own frame with base acceleration
        -gravity, backward recursion (eq. 3.46-3.47), joint torques with springs and
        dampers (eq. 3.48); axial forces for the arc-length coordinates. Eq. 3.36 prints
        N = I omega + ...; the Euler equation used here is N = I alpha + omega x (I omega).
        """
        q = self._check("q", q)
        qd = self._check("qd", qd)
        qdd = self._check("qdd", qdd)
        qf = self.B @ q + self.b0
        qdf = self.B @ qd
        qddf = self.B @ qdd
        # Forward recursion over the full joints: angular velocity, angular and linear
        # acceleration of every frame's origin, in that frame.
        w = np.zeros(3)
        dw = np.zeros(3)
        a = -self.gravity
        local = []  # (rotation or None, translation) of every full joint
        wrench = [None] * len(self.full_kind)  # body force and moment about each frame's origin
        bodies_at = {}
        for b, f in enumerate(self.body_joint):
            bodies_at.setdefault(f, []).append(b)
        for f, kind in enumerate(self.full_kind):
            x, xd, xdd = qf[f], qdf[f], qddf[f]
            if kind == SLIDE:
                # Translation along z (p* of eq. 3.40-3.41).
                p = _EZ * x
                a = a + cross(dw, p) + cross(w, cross(w, p)) + 2.0 * cross(w, _EZ * xd) + _EZ * xdd
                local.append((None, p))
            else:
                # u joint (eq. 3.38-3.41, odd i) about x, v joint (even i) about y.
                axis, R = (_EX, rot_x(x)) if kind == ROT_X else (_EY, rot_y(x))
                dw = R.T @ (dw + axis * xdd + cross(w, axis * xd))
                w = R.T @ (w + axis * xd)
                a = R.T @ a
                local.append((R, None))
            force, moment = np.zeros(3), np.zeros(3)
            for b in bodies_at.get(f, ()):
                # Centre of mass behind the frame's origin (s-hat of eq. 3.42-3.43).
                r_c = -_EZ * self.body_com_offset[b]
                a_c = a + cross(dw, r_c) + cross(w, cross(w, r_c))
                inertia = self.body_inertia[b]
                F = self.body_mass[b] * a_c  # eq. 3.44
                N = inertia * dw + cross(w, inertia * w)  # eq. 3.45
                force = force + F
                moment = moment + cross(r_c, F) + N
            wrench[f] = (force, moment)
        # Backward recursion (eq. 3.46-3.47): the wrench every joint transmits, about its frame's
        # origin; the joint's generalized force is its component along the axis (eq. 3.48).
        tau_full = [None] * len(self.full_kind)
        f_next, n_next = np.zeros(3), np.zeros(3)
        for f in reversed(range(len(self.full_kind))):
            force, moment = wrench[f]
            f_b = f_next + force
            n_b = n_next + moment
            R, p = local[f]
            if R is None:
                tau_full[f] = f_b[2]
                f_next, n_next = f_b, n_b + cross(p, f_b)
            else:
                tau_full[f] = n_b[0] if self.full_kind[f] == ROT_X else n_b[1]
                f_next, n_next = R @ f_b, R @ n_b
        tau = self.B.T @ np.array(tau_full)
        return tau + self.elastic_forces(q) + self.damping_forces(qd)

    def forward_dynamics(
        self, q: ScalarVector, qd: ScalarVector, tau: ScalarVector, method: str = "newton_euler"
    ) -> np.ndarray:
        """qdd from M qdd + C qd + G + E + R = tau.

        method "newton_euler": bias terms from ``inverse_dynamics(q, qd, 0)``;
        "euler_lagrange": from ``coriolis_matrix``, ``gravity_forces``, ``elastic_forces``
        and ``damping_forces``. Both use ``mass_matrix``.
        """
        if not isinstance(method, str) or method not in ("newton_euler", "euler_lagrange"):
            raise ValueError(
                f"method must be 'newton_euler' or 'euler_lagrange', got {method!r:.100}"
            )
        q, qd, tau = self._check("q", q), self._check("qd", qd), self._check("tau", tau)
        if method == "newton_euler":
            bias = self.inverse_dynamics(q, qd, 0.0 * np.asarray(qd))
        elif method == "euler_lagrange":
            bias = (
                self.coriolis_matrix(q, qd) @ qd
                + self.gravity_forces(q)
                + self.elastic_forces(q)
                + self.damping_forces(qd)
            )
        else:
            raise ValueError(f"method must be 'newton_euler' or 'euler_lagrange', got {method!r}")
        return solve_spd(self.mass_matrix(q), tau - bias)

    def static_residual(self, q: ScalarVector, tau: ScalarVector) -> np.ndarray:
        """E(q) + G(q) - tau: zero at a static equilibrium under constant tau."""
        return self.elastic_forces(q) + self.gravity_forces(q) - self._check("tau", tau)


def scaled_model(model: PccModel, mass: float = 1.0, stiffness: float = 1.0) -> PccModel:
    """``model`` with every section's mass times ``mass`` and its stiffnesses (k_u, k_v, k_s)
    times ``stiffness``, the rest as it is: a controller's or an estimator's model that far
    from the plant (``model`` itself when both are 1)."""
    from dataclasses import replace

    from continuum_drake.validation import require_positive

    require_positive("mass", mass)
    require_positive("stiffness", stiffness)
    if mass == 1.0 and stiffness == 1.0:
        return model
    sections = [
        replace(
            s,
            mass=s.mass * mass,
            k_u=s.k_u * stiffness,
            k_v=s.k_v * stiffness,
            k_s=s.k_s * stiffness,
        )
        for s in model.sections
    ]
    return PccModel(
        sections, model.segments_per_section, model.extensible, model.gravity, model.joint_placement
    )
