"""Tendons routed through spacer disks along a PCC chain: their path lengths, routing Jacobian,
wrap angles and the generalized forces their tensions apply (docs/tendons.md).

A disk sits at the base and at every segment's end of a ``PccModel``. Tendon k of section i
(``TendonRouting``) passes a hole in every disk from the base to section i's last disk, where it
is anchored, at ``offset`` [m] from the backbone and the angle
alpha_ik = phase + 2 pi (k + i / N) / m (m tendons per section, N sections): the tendons of the
distal sections pass through the proximal ones (coupling), between theirs. Between two disks the
tendon is straight, so its path length is the sum of the hole-to-hole chords and the tension of
each chord pulls its two holes together: the generalized force is -sum T_piece dl_piece/dq,
exact virtual work (as MuJoCo's spatial tendons through sites compute it).

Friction is the capstan law at every hole: the tension falls by exp(-mu beta s) across a hole,
beta the angle between the incoming and outgoing chords (at the base the tendon enters along the
backbone) and s = tanh(v / v_eps) the direction in which the tendon slides through the hole
(v > 0: drawn towards the motor, the tension falls towards the anchor; v < 0 released, it
rises). ``mu = 0`` (the default) is frictionless routing.

The kernel is written once as scalar loops: numba compiles it for float, and the same function
runs uncompiled on AutoDiffXd arrays (``TendonActuation``'s scalar conversion).
"""

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from continuum_drake.pcc.model import ROT_X, SLIDE, PccModel
from continuum_drake.validation import (
    require_choice,
    require_fields,
    require_int,
    require_nonnegative,
    require_positive,
)

CONTROL_MODES = ("tension", "displacement")
"""What a tendon's motor is commanded in: its tension [N] (an ideal force source), or its
position [m] (the tendon taken up), the tension then coming through the tendon's elasticity."""

MIN_CHORD = 1e-9
"""Shortest chord [m] the kernel divides by (coincident holes, of a section shrunk to nothing,
would divide by zero)."""

MAX_TENDONS_PER_SECTION = 64
"""Most tendons a section may route."""


@dataclass
class TendonRouting:
    """How the tendons of every section are routed and driven (defaults: the Tendril's, chosen:
    the dissertation gives no routing)."""

    tendons_per_section: int = 3
    """Tendons anchored at each section's end, evenly spaced around the backbone (>= 1; 3 and 4
    are the usual designs)."""
    offset: float = 0.006
    """Distance of every hole from the backbone [m] (inside the Tendril's 8 mm spacers)."""
    phase: float = 0.0
    """Angle of section 0's first tendon from the disk's x axis [rad]; section i's are turned
    by a further 2 pi i / (N m), between the proximal ones'."""
    friction: float = 0.0
    """Capstan friction coefficient mu of every hole (0: frictionless routing)."""
    friction_velocity: float = 1e-4
    """Sliding speed [m/s] over which the friction's direction is regularised (tanh)."""
    stiffness: float = 2.0e4
    """Elasticity of each tendon between its motor and the robot [N/m] (displacement control)."""
    damping: float = 20.0
    """Damping of that elasticity [N s/m], on the tendon's robot side."""

    def __post_init__(self) -> None:
        require_fields(self)
        require_int(
            "routing.tendons_per_section", self.tendons_per_section, 1, MAX_TENDONS_PER_SECTION
        )
        require_positive("routing.offset", self.offset)
        if not math.isfinite(self.phase):
            raise ValueError(f"routing.phase must be a finite angle [rad], got {self.phase!r}")
        require_nonnegative("routing.friction", self.friction)
        require_positive("routing.friction_velocity", self.friction_velocity)
        require_positive("routing.stiffness", self.stiffness)
        require_nonnegative("routing.damping", self.damping)


def _routing_kernel(
    qf,
    qdf,
    kinds,
    per_segment,
    disk_joint,
    tendon_end,
    hole_local,
    friction,
    friction_velocity,
    mode,
    command,
    rest_lengths,
    stiffness,
    damping,
    R_after,
    o_after,
    axes,
    origins,
    holes,
    chords,
    dl,
    tau_full,
    lengths,
    rates,
    tensions,
    anchor_tensions,
):
    """Path lengths, their rates, the motor and anchor tensions and the full-coordinate
    generalized force of every tendon, written into the last eight arrays (scalar loops; any
    scalar type that supports sqrt, exp, tanh and arctan2)."""
    F = kinds.shape[0]
    # The frames: R and o after every full joint (eq. 3.1-3.4 composed).
    r00, r01, r02 = 1.0 + 0.0 * qf[0], 0.0 * qf[0], 0.0 * qf[0]
    r10, r11, r12 = 0.0 * qf[0], 1.0 + 0.0 * qf[0], 0.0 * qf[0]
    r20, r21, r22 = 0.0 * qf[0], 0.0 * qf[0], 1.0 + 0.0 * qf[0]
    o0, o1, o2 = 0.0 * qf[0], 0.0 * qf[0], 0.0 * qf[0]
    for f in range(F):
        origins[f, 0], origins[f, 1], origins[f, 2] = o0, o1, o2
        x = qf[f]
        k = kinds[f]
        if k == SLIDE:
            axes[f, 0], axes[f, 1], axes[f, 2] = r02, r12, r22
            o0, o1, o2 = o0 + r02 * x, o1 + r12 * x, o2 + r22 * x
        elif k == ROT_X:
            axes[f, 0], axes[f, 1], axes[f, 2] = r00, r10, r20
            c, s = np.cos(x), np.sin(x)
            r01, r02 = c * r01 + s * r02, -s * r01 + c * r02
            r11, r12 = c * r11 + s * r12, -s * r11 + c * r12
            r21, r22 = c * r21 + s * r22, -s * r21 + c * r22
        else:
            axes[f, 0], axes[f, 1], axes[f, 2] = r01, r11, r21
            c, s = np.cos(x), np.sin(x)
            r00, r02 = c * r00 - s * r02, s * r00 + c * r02
            r10, r12 = c * r10 - s * r12, s * r10 + c * r12
            r20, r22 = c * r20 - s * r22, s * r20 + c * r22
        R_after[f, 0, 0], R_after[f, 0, 1], R_after[f, 0, 2] = r00, r01, r02
        R_after[f, 1, 0], R_after[f, 1, 1], R_after[f, 1, 2] = r10, r11, r12
        R_after[f, 2, 0], R_after[f, 2, 1], R_after[f, 2, 2] = r20, r21, r22
        o_after[f, 0], o_after[f, 1], o_after[f, 2] = o0, o1, o2
    # The holes: disk 0 is the base, disk d >= 1 rides on full joint disk_joint[d].
    T = hole_local.shape[0]
    D = disk_joint.shape[0]
    for d in range(D):
        g = disk_joint[d]
        for t in range(T):
            if d > tendon_end[t]:
                continue
            hx, hy = hole_local[t, 0], hole_local[t, 1]
            if g < 0:
                holes[d, t, 0], holes[d, t, 1], holes[d, t, 2] = (
                    hx + 0.0 * qf[0],
                    hy + 0.0 * qf[0],
                    0.0 * qf[0],
                )
            else:
                for a in range(3):
                    holes[d, t, a] = o_after[g, a] + R_after[g, a, 0] * hx + R_after[g, a, 1] * hy
    # The chords (piece j from disk j to j + 1 crosses segment j) and d l / d qf of their
    # segment's joints (only those change a chord's length).
    for t in range(T):
        total = 0.0 * qf[0]
        rate = 0.0 * qf[0]
        for j in range(tendon_end[t]):
            d0 = holes[j + 1, t, 0] - holes[j, t, 0]
            d1 = holes[j + 1, t, 1] - holes[j, t, 1]
            d2 = holes[j + 1, t, 2] - holes[j, t, 2]
            length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if length < MIN_CHORD:  # coincident holes (an extensible section shrunk to nothing)
                length = length * 0.0 + MIN_CHORD
            e0, e1, e2 = d0 / length, d1 / length, d2 / length
            chords[j, t, 0], chords[j, t, 1], chords[j, t, 2] = e0, e1, e2
            chords[j, t, 3] = length
            total = total + length
            for p in range(per_segment):
                g = per_segment * j + p
                a0, a1, a2 = axes[g, 0], axes[g, 1], axes[g, 2]
                if kinds[g] == SLIDE:
                    value = e0 * a0 + e1 * a1 + e2 * a2
                else:  # e . (axis x (hole - origin))
                    w0 = holes[j + 1, t, 0] - origins[g, 0]
                    w1 = holes[j + 1, t, 1] - origins[g, 1]
                    w2 = holes[j + 1, t, 2] - origins[g, 2]
                    value = (
                        e0 * (a1 * w2 - a2 * w1)
                        + e1 * (a2 * w0 - a0 * w2)
                        + e2 * (a0 * w1 - a1 * w0)
                    )
                dl[j, t, p] = value
                rate = rate + value * qdf[g]
        lengths[t] = total
        rates[t] = rate
        # The motor's tension (>= 0; a slack tendon pulls nothing).
        if mode == 0:
            tension = command[t] if command[t] > 0.0 else 0.0 * command[t]
        else:
            stretch = total - rest_lengths[t] + command[t]
            tension = stiffness * stretch + damping * rate if stretch > 0.0 else 0.0 * stretch
            if tension < 0.0:
                tension = 0.0 * tension
        tensions[t] = tension
        # Capstan friction hole by hole, base to anchor, and the generalized force.
        i0, i1, i2 = 0.0, 0.0, 1.0  # the tendon enters the base disk along the backbone
        beyond = rate  # d/dt of the path beyond hole j
        for j in range(tendon_end[t]):
            e0, e1, e2 = chords[j, t, 0], chords[j, t, 1], chords[j, t, 2]
            if friction > 0.0:
                c0, c1, c2 = i1 * e2 - i2 * e1, i2 * e0 - i0 * e2, i0 * e1 - i1 * e0
                sine = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2 + 1e-18)
                beta = np.arctan2(sine, i0 * e0 + i1 * e1 + i2 * e2)
                sliding = np.tanh(-beyond / friction_velocity)
                tension = tension * np.exp(-friction * beta * sliding)
            for p in range(per_segment):
                g = per_segment * j + p
                tau_full[g] = tau_full[g] - tension * dl[j, t, p]
                beyond = beyond - dl[j, t, p] * qdf[g]
            i0, i1, i2 = e0, e1, e2
        anchor_tensions[t] = tension
    return 0


_compiled_kernel = njit(cache=True)(_routing_kernel)


@njit(cache=True)
def _compiled_evaluate(
    qf, qdf, kinds, per_segment, disk_joint, tendon_end, hole_local, friction, friction_velocity,
    mode, command, rest_lengths, stiffness, damping,
):  # fmt: skip
    """``_routing_kernel`` for float with its arrays allocated here (no Python allocation)."""
    F, T, S = kinds.shape[0], hole_local.shape[0], disk_joint.shape[0] - 1
    holes, dl = np.zeros((S + 1, T, 3)), np.zeros((S, T, per_segment))
    tau_full = np.zeros(F)
    lengths, rates, tensions, anchors = np.zeros(T), np.zeros(T), np.zeros(T), np.zeros(T)
    _compiled_kernel(
        qf, qdf, kinds, per_segment, disk_joint, tendon_end, hole_local, friction,
        friction_velocity, mode, command, rest_lengths, stiffness, damping,
        np.zeros((F, 3, 3)), np.zeros((F, 3)), np.zeros((F, 3)), np.zeros((F, 3)), holes,
        np.zeros((S, T, 4)), dl, tau_full, lengths, rates, tensions, anchors,
    )  # fmt: skip
    return holes, dl, tau_full, lengths, rates, tensions, anchors


@njit(cache=True)
def _compiled_forces(
    B, b0, kinds, per_segment, disk_joint, tendon_end, hole_local, constants, rest_lengths, x,
    mode, command,
):  # fmt: skip
    """(generalized force (nq), lengths, tensions, anchor tensions) for float state x = [q; qd],
    the projections onto the full chain included."""
    n = B.shape[1]
    qf = B @ x[:n] + b0
    qdf = B @ x[n:]
    holes, dl, tau_full, lengths, rates, tensions, anchors = _compiled_evaluate(
        qf, qdf, kinds, per_segment, disk_joint, tendon_end, hole_local, constants[0],
        constants[1], mode, command, rest_lengths, constants[2], constants[3],
    )  # fmt: skip
    return B.T @ tau_full, lengths, tensions, anchors


class TendonGeometry:
    """The tendons of ``routing`` on the chain of ``model``: hole layout, path lengths, routing
    Jacobian and generalized forces (float through the compiled kernel, AutoDiffXd through the
    same loops in Python)."""

    def __init__(self, model: PccModel, routing: TendonRouting = TendonRouting()) -> None:
        if not isinstance(model, PccModel):
            raise ValueError(f"model must be a PccModel, got {type(model).__name__}")
        if not isinstance(routing, TendonRouting):
            raise ValueError(f"routing must be a TendonRouting, got {type(routing).__name__}")
        self.model, self.routing = model, replace(routing)  # its own copy: changes cannot reach it
        N, n, m = model.num_sections, model.segments_per_section, routing.tendons_per_section
        self.num_tendons = N * m
        self.tendon_section = np.repeat(np.arange(N), m)
        """The section whose end each tendon is anchored at."""
        k = np.tile(np.arange(m), N)
        self.angles = routing.phase + 2 * np.pi * (k + self.tendon_section / N) / m
        """Each tendon's hole angle around the backbone [rad]."""
        self.hole_local = routing.offset * np.stack(
            [np.cos(self.angles), np.sin(self.angles)], axis=1
        )
        self.tendon_end = (self.tendon_section + 1) * n
        """The disk each tendon is anchored at (disk 0 the base, disk j + 1 segment j's end)."""
        self._kinds = np.ascontiguousarray(model.full_kind, dtype=np.int64)
        self._per_segment = self._kinds.size // model.num_segments
        self._disk_joint = np.concatenate([[-1], model.segment_end_joint]).astype(np.int64)
        self._tendon_end = self.tendon_end.astype(np.int64)
        self._B = np.ascontiguousarray(model.B, dtype=float)
        self._b0 = np.ascontiguousarray(model.b0, dtype=float)
        self._constants = np.array(
            [routing.friction, routing.friction_velocity, routing.stiffness, routing.damping],
            dtype=float,
        )
        self.rest_lengths = np.zeros(self.num_tendons)
        self.rest_lengths = self.evaluate(model.rest_q, np.zeros(model.nq))["lengths"]
        """Path lengths [m] of the straight robot at rest: a motor at position 0 holds its tendon
        just taut there."""
        self._fixed = (
            self._B,
            self._b0,
            self._kinds,
            self._per_segment,
            self._disk_joint,
            self._tendon_end,
            self.hole_local,
            self._constants,
            self.rest_lengths,
        )

    def evaluate(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        command: np.ndarray | None = None,
        mode: str = "tension",
    ) -> dict[str, np.ndarray]:
        """Every tendon's ``lengths`` [m], ``rates`` [m/s], motor ``tensions`` and
        ``anchor_tensions`` [N], and the ``generalized_force`` (nq) [N m, N] at (q, qd) under
        ``command`` (tensions [N] or motor positions [m], per ``mode``; default zero)."""
        m, T = self.model, self.num_tendons
        require_choice("mode", mode, CONTROL_MODES)
        q, qd = m.check_coordinates("q", q), m.check_coordinates("qd", qd)
        scalar = object if q.dtype == object or qd.dtype == object else np.float64
        if scalar is np.float64:
            q, qd = q.astype(float), qd.astype(float)
        command = np.zeros(T) if command is None else self._command(command)
        qf = m.B @ q + m.b0
        qdf = m.B @ qd
        args = (
            qf,
            qdf,
            self._kinds,
            self._per_segment,
            self._disk_joint,
            self._tendon_end,
            self.hole_local,
            float(self.routing.friction),
            float(self.routing.friction_velocity),
            CONTROL_MODES.index(mode),
            command,
            self.rest_lengths,
            float(self.routing.stiffness),
            float(self.routing.damping),
        )
        names = ("holes", "dl", "tau_full", "lengths", "rates", "tensions", "anchor_tensions")
        if scalar is np.float64:
            out = dict(zip(names, _compiled_evaluate(*args)))
        else:
            F, S, D = self._kinds.size, m.num_segments, m.num_segments + 1

            def empty(*shape):
                return np.zeros(shape, dtype=object)

            frames = (empty(F, 3, 3), empty(F, 3), empty(F, 3), empty(F, 3))
            shapes = ((D, T, 3), (S, T, self._per_segment), (F,), (T,), (T,), (T,), (T,))
            out = {name: empty(*shape) for name, shape in zip(names, shapes)}
            _routing_kernel(
                *args,
                *frames,
                out["holes"],
                empty(S, T, 4),
                out["dl"],
                *(out[name] for name in names[2:]),
            )
        out["generalized_force"] = m.B.T @ out["tau_full"]
        return out

    def _command(self, command):
        try:
            command = np.asarray(command)
        except ValueError:
            command = None
        if command is None or command.shape != (self.num_tendons,):
            raise ValueError(f"command must hold {self.num_tendons} values, one per tendon")
        if command.dtype != object:
            command = command.astype(float)
            if not np.all(np.isfinite(command)):
                raise ValueError(f"command must be finite, got {command}")
        return command

    def forces(
        self, x: np.ndarray, command: np.ndarray, mode: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The float fast path of ``evaluate`` for x = [q; qd] (2 nq finite floats, entries
        within the model's ``MAX_MAGNITUDE``), ``command`` (one finite float per tendon) and
        ``mode`` an index into ``CONTROL_MODES``: (generalized force, lengths, tensions, anchor
        tensions). Shapes are checked; values are the caller's to check."""
        n = self.model.nq
        if x.shape != (2 * n,) or command.shape != (self.num_tendons,) or mode not in (0, 1):
            raise ValueError(
                f"forces needs x of shape ({2 * n},), command of shape ({self.num_tendons},) and "
                f"mode 0 or 1, got {x.shape}, {command.shape} and {mode!r}"
            )
        return _compiled_forces(*self._fixed, x, mode, command)

    def lengths(self, q: np.ndarray) -> np.ndarray:
        """Path length of every tendon [m] at q."""
        return self.evaluate(q, np.zeros(self.model.nq))["lengths"]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(num_tendons, nq) routing Jacobian dL/dq at q [m/rad, m/m]: tensions t apply the
        generalized force -J^T t (frictionless)."""
        out = self.evaluate(q, np.zeros(self.model.nq))
        m, P = self.model, self._per_segment
        J_full = np.zeros((self.num_tendons, self._kinds.size), dtype=out["dl"].dtype)
        for t in range(self.num_tendons):
            for j in range(self.tendon_end[t]):
                J_full[t, P * j : P * (j + 1)] = out["dl"][j, t]
        return J_full @ m.B

    def hole_positions(self, q: np.ndarray) -> np.ndarray:
        """(num_disks, num_tendons, 3) hole positions in the base frame [m] (rows beyond a
        tendon's anchor disk are zero)."""
        return self.evaluate(q, np.zeros(self.model.nq))["holes"]


__all__ = ["CONTROL_MODES", "TendonRouting", "TendonGeometry"]
