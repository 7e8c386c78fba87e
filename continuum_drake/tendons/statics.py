"""Static shapes under constant tendon tensions: ``static_shape`` (the PCC model and its routing,
by minimising the potential energy) and ``MujocoTendonTwin`` (the same robot in MuJoCo, with
its spatial tendons through sites, solved and simulated on its own forces): the independent
reference of tests/tendons and ``make bench`` (docs/tendons.md)."""

from typing import Optional

import numpy as np
from scipy.optimize import minimize, root

from continuum_drake.pcc.model import PccModel
from continuum_drake.pcc.multibody_chain import multibody_projection
from continuum_drake.tendons.routing import TendonGeometry
from continuum_drake.validation import require_int


def _tensions(geometry: TendonGeometry, tensions: np.ndarray) -> np.ndarray:
    tensions = np.asarray(tensions, dtype=float)
    if tensions.shape != (geometry.num_tendons,) or not np.all(np.isfinite(tensions)):
        raise ValueError(
            f"tensions must be {geometry.num_tendons} finite numbers [N], got {tensions!r:.100}"
        )
    if np.any(tensions < 0):
        raise ValueError(f"tensions must be >= 0 N (a tendon cannot push), got {tensions}")
    return tensions


def static_shape(
    geometry: TendonGeometry, tensions: np.ndarray, q0: Optional[np.ndarray] = None
) -> np.ndarray:
    """The joint coordinates q of the static equilibrium under constant, frictionless
    ``tensions`` [N]: the minimum of the potential energy P(q) + sum t L(q) (springs, gravity,
    tendons; its gradient E + G + J^T t), from ``q0`` (default straight) by BFGS, polished by
    Powell's hybrid method on the gradient. ``RuntimeError`` if it does not converge."""
    model = geometry.model
    tensions = _tensions(geometry, tensions)
    zero = np.zeros(model.nq)

    def energy(q):
        out = geometry.evaluate(q, zero, tensions)
        value = model.potential_energy(q) + tensions @ out["lengths"]
        gradient = model.elastic_forces(q) + model.gravity_forces(q) - out["generalized_force"]
        return value, gradient

    start = model.rest_q if q0 is None else model.check_coordinates("q0", q0)
    result = minimize(energy, start, jac=True, method="BFGS", options={"gtol": 1e-12})
    gradient = energy(result.x)[1]
    if np.abs(gradient).max() > 1e-8:
        raise RuntimeError(
            f"static_shape did not converge: |gradient| {np.abs(gradient).max():.3g}"
        )
    return result.x


class MujocoTendonTwin:
    """``model`` with the tendons of ``geometry`` in MuJoCo (``multibody.to_mjcf``): spatial
    tendons through sites at the holes, a tension motor each. MuJoCo computes the tendons' lengths,
    moment arms and forces itself; only the coordinates are mapped (``multibody_projection``)."""

    def __init__(self, geometry: TendonGeometry, timestep: Optional[float] = None) -> None:
        import mujoco

        from continuum_drake.multibody import to_mjcf

        self.geometry, self.model = geometry, geometry.model
        self._mujoco = mujoco
        self.mj_model = mujoco.MjModel.from_xml_string(
            to_mjcf(self.model, timestep=timestep, tendons=geometry)
        )
        self.data = mujoco.MjData(self.mj_model)
        self._P, self._p0 = multibody_projection(self.model)
        self._P_inverse = np.linalg.pinv(self._P)
        self._tip = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_SITE, "tip")

    def coordinates(self, qpos: np.ndarray) -> np.ndarray:
        """The model's q of MuJoCo's qpos."""
        return self._P_inverse @ (qpos - self._p0)

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's qpos of the model's q."""
        return self._P @ q + self._p0

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's tip site in the world [m] at the model's q."""
        self.data.qpos[:] = self.qpos(q)
        self._mujoco.mj_kinematics(self.mj_model, self.data)
        return self.data.site_xpos[self._tip].copy()

    def _residual(self, qpos, tensions):
        d = self.data
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, tensions
        self._mujoco.mj_forward(self.mj_model, d)
        return d.qfrc_passive + d.qfrc_actuator - d.qfrc_bias

    def static_shape(self, tensions: np.ndarray, ramp: int = 8) -> np.ndarray:
        """The model's q of MuJoCo's static equilibrium under ``tensions`` [N]: the root of its
        own generalized forces (springs, tendon motors, gravity), the tensions ramped up in
        ``ramp`` steps from the straight robot (scipy's hybrid Powell). ``RuntimeError`` if it
        does not converge."""
        tensions = _tensions(self.geometry, tensions)
        require_int("ramp", ramp, 1)
        qpos = self.qpos(self.model.rest_q)
        for k in range(1, ramp + 1):
            result = root(self._residual, qpos, args=(tensions * k / ramp,), tol=1e-14)
            qpos = result.x
        residual = np.abs(self._residual(qpos, tensions)).max()
        if residual > 1e-9:
            raise RuntimeError(f"MujocoTendonTwin.static_shape did not converge: {residual:.3g}")
        return self.coordinates(qpos)

    def simulate(
        self, tensions: np.ndarray, duration: float, sample_period: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(times [s], q per sample) of MuJoCo's RK4 run from the straight robot at rest under
        constant ``tensions`` [N]."""
        tensions = _tensions(self.geometry, tensions)
        mujoco, d = self._mujoco, self.data
        mujoco.mj_resetData(self.mj_model, d)
        d.qpos[:] = self.qpos(self.model.rest_q)
        d.ctrl[:] = tensions
        every = max(1, round(sample_period / self.mj_model.opt.timestep))
        times, qs = [0.0], [self.coordinates(d.qpos.copy())]
        steps = round(duration / self.mj_model.opt.timestep)
        for k in range(1, steps + 1):
            mujoco.mj_step(self.mj_model, d)
            if k % every == 0:
                times.append(d.time)
                qs.append(self.coordinates(d.qpos.copy()))
        return np.array(times), np.array(qs)


def tip_difference(model: PccModel, q_a: np.ndarray, q_b: np.ndarray) -> float:
    """|tip(q_a) - tip(q_b)| [m] of ``model``."""
    return float(np.linalg.norm(model.tip_position(q_a) - model.tip_position(q_b)))


__all__ = ["MujocoTendonTwin", "static_shape", "tip_difference"]
