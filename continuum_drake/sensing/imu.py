"""Where a PCC robot's IMUs sit and what they read: ``imu_placements`` (3.3.2: the midpoint and
the end of every section), ``SensorKinematics`` (the readings of those placements and of the
tip marker, and their Jacobians, through Drake's MultibodyPlant algebra on the model's chain)
and ``ImuArray`` (the ideal gyroscope and accelerometer signals as a ``LeafSystem``)."""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from continuum_drake.pcc import PccModel
from continuum_drake.pcc.multibody_chain import (
    DeclarePlantScratch,
    PlantScratch,
    internal_plant,
    multibody_projection,
    plant_scratch,
)
from continuum_drake.validation import require_instance


@dataclass(frozen=True)
class ImuPlacement:
    """An IMU on segment ``segment`` of section ``section`` at ``point`` [m] in the segment's
    link frame (``seg{segment}`` of ``to_sdf``), its axes the link's."""

    name: str
    section: int
    segment: int
    point: tuple


def imu_placements(model: PccModel) -> list[ImuPlacement]:
    """The IMUs of 3.3.2 on ``model``: at each section's midpoint and end, in arc length (the
    base IMU of a section is the previous section's end, or the fixed base). A midpoint inside a
    segment (an odd number of segments) sits at that segment's middle."""
    require_instance("model", model, PccModel)
    n = model.segments_per_section
    base_frame = model.joint_placement == "base"
    placements = []
    for i in range(model.num_sections):
        for where, fraction_of_section in (("mid", 0.5), ("end", 1.0)):
            position = fraction_of_section * n  # in segments from the section's base
            j = min(n - 1, int(np.ceil(position - 1e-9)) - 1)
            fraction = position - j  # along segment j, in (0, 1]
            j += i * n
            l0 = model.segment_rest_length[j]
            z = l0 * (fraction if base_frame else fraction - 0.5)
            placements.append(ImuPlacement(f"s{i}_{where}", i, j, (0.0, 0.0, float(z))))
    return placements


@dataclass
class ChainJacobians:
    """The linear parts of the readings at one q (``SensorKinematics.jacobians``): ``gyro``
    (3 count, nq) d gyros / d qd, ``point`` (3 count, nq) d a_P / d qdd in the segments' frames,
    ``static_specific_forces`` (3 count,) -R_WB^T g and ``velocity_specific_forces`` R_WB^T
    a_bias (the points' acceleration at qdd = 0) [m/s^2], ``tip`` (3,) [m] and ``tip_jacobian``
    (3, nq): the accelerometers read static + velocity + point @ qdd."""

    gyro: np.ndarray
    point: np.ndarray
    static_specific_forces: np.ndarray
    velocity_specific_forces: np.ndarray
    tip: np.ndarray
    tip_jacobian: np.ndarray


def joint_mask(plant: MultibodyPlant, bodies: list) -> np.ndarray:
    """(len(bodies), nv) of 0 and 1: 1 where velocity j of ``plant`` moves body k (Drake's
    ``GetBodiesKinematicallyAffectedBy``)."""
    mask = np.zeros((len(bodies), plant.num_velocities()))
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() == 0:
            continue
        moved = set(plant.GetBodiesKinematicallyAffectedBy([index]))
        columns = slice(joint.velocity_start(), joint.velocity_start() + joint.num_velocities())
        for k, body in enumerate(bodies):
            if body.index() in moved:
                mask[k, columns] = 1.0
    return mask


class SensorKinematics:
    """The ideal readings of ``placements`` on ``model`` (default ``imu_placements``) and of
    the tip marker (``jacobians().tip``: the end of the last segment [m], base frame): each
    gyroscope the angular velocity of its segment in the segment's frame [rad/s], each
    accelerometer the specific force R_WB^T (a_WP - g) at its point [m/s^2], through a
    MultibodyPlant of the model's chain (``internal_plant``; coordinates mapped by
    ``multibody_projection``). ``scratch`` (a ``PlantScratch`` of ``plant``) lends a context."""

    def __init__(self, model: PccModel, placements=None) -> None:
        self.model = model
        self.placements = imu_placements(model) if placements is None else list(placements)
        self.plant = internal_plant(model)
        self.P, self.p0 = multibody_projection(model)
        self.bodies = [self.plant.GetBodyByName(f"seg{p.segment}") for p in self.placements]
        self.points = [np.array(p.point, dtype=float) for p in self.placements]
        self.count = len(self.placements)
        from continuum_drake.pcc.multibody_chain import segment_end_offset

        self.tip_body = self.plant.GetBodyByName(f"seg{model.num_segments - 1}")
        self.tip_point = np.array([0.0, 0.0, segment_end_offset(model)[-1]])
        self.joint_mask = joint_mask(self.plant, self.bodies)
        """(count, nv): 1 where a velocity of the plant moves the IMU's segment."""
        self._points = np.array(self.points).reshape(-1, 3)

    def scratch(self) -> PlantScratch:
        """A fresh scratch context of the plant."""
        return PlantScratch(self.plant)

    def _set(self, scratch, q, qd):
        self.plant.SetPositionsAndVelocities(
            scratch.context, np.concatenate([self.P @ q + self.p0, self.P @ qd])
        )

    def rotations(self, scratch: PlantScratch, q: np.ndarray) -> list[np.ndarray]:
        """R_WB (3x3) of each IMU's segment at q."""
        self._set(scratch, q, np.zeros_like(q))
        return [
            self.plant.EvalBodyPoseInWorld(scratch.context, b).rotation().matrix()
            for b in self.bodies
        ]

    def gyros(self, scratch: PlantScratch, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """(3 count,) angular velocities [rad/s], each in its segment's frame."""
        self._set(scratch, q, qd)
        out = []
        for body in self.bodies:
            R = self.plant.EvalBodyPoseInWorld(scratch.context, body).rotation().matrix()
            w = self.plant.EvalBodySpatialVelocityInWorld(scratch.context, body).rotational()
            out.append(R.T @ w)
        return np.concatenate(out)

    def specific_forces(
        self, scratch: PlantScratch, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
    ) -> np.ndarray:
        """(3 count,) specific forces [m/s^2], each in its segment's frame."""
        self._set(scratch, q, qd)
        ctx = scratch.context
        accelerations = self.plant.CalcSpatialAccelerationsFromVdot(ctx, self.P @ qdd)
        out = []
        for body, point in zip(self.bodies, self.points):
            X = self.plant.EvalBodyPoseInWorld(ctx, body)
            R = X.rotation().matrix()
            w = self.plant.EvalBodySpatialVelocityInWorld(ctx, body).rotational()
            a = accelerations[int(body.index())].Shift(R @ point, w).translational()
            out.append(R.T @ (a - self.model.gravity))
        return np.concatenate(out)

    def jacobians(
        self, scratch: PlantScratch, q: np.ndarray, qd: np.ndarray, state_set: bool = False
    ) -> "ChainJacobians":
        """The readings' linear parts at (q, qd), from one setting of the plant:
        ``ChainJacobians``. On a chain a point of segment k moves with the joints up to k as
        the same point fixed to the last segment would, so one Jacobian of all the points in
        the last segment's frame, each masked to its segment's joints (``joint_mask``), gives
        them all. ``state_set``: the scratch already holds (q, qd) (its kinematics are
        reused)."""
        if not state_set:
            self._set(scratch, q, qd)
        plant, ctx, world = self.plant, scratch.context, self.plant.world_frame()
        kv = JacobianWrtVariable.kV
        poses = np.array([plant.EvalBodyPoseInWorld(ctx, b).GetAsMatrix34() for b in self.bodies])
        R, Rt = poses[:, :, :3], poses[:, :, :3].transpose(0, 2, 1)  # (count, 3, 3)
        points_W = (R @ self._points[:, :, None])[:, :, 0] + poses[:, :, 3]
        tip = plant.EvalBodyPoseInWorld(ctx, self.tip_body).GetAsMatrix34()
        tip_frame = self.tip_body.body_frame()
        points_T = tip[:, :3].T @ (points_W - tip[:, 3]).T  # (3, count) in the tip's frame
        mask = self.joint_mask[:, None, :]
        J_points = plant.CalcJacobianTranslationalVelocity(
            ctx, kv, tip_frame, points_T, world, world
        ).reshape(self.count, 3, -1)
        J_angular = plant.CalcJacobianAngularVelocity(ctx, kv, tip_frame, world, world)
        bias = np.array(
            [
                plant.CalcBiasTranslationalAcceleration(ctx, kv, b.body_frame(), p, world, world)[
                    :, 0
                ]
                for b, p in zip(self.bodies, self.points)
            ]
        )
        J_tip = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kQDot, tip_frame, self.tip_point, world, world
        )
        return ChainJacobians(
            gyro=(Rt @ (J_angular * mask)).reshape(3 * self.count, -1) @ self.P,
            point=(Rt @ (J_points * mask)).reshape(3 * self.count, -1) @ self.P,
            static_specific_forces=(Rt @ -self.model.gravity).ravel(),
            velocity_specific_forces=(Rt @ bias[:, :, None]).ravel(),
            tip=tip[:, :3] @ self.tip_point + tip[:, 3],
            tip_jacobian=J_tip @ self.P,
        )

    def static_specific_forces(self, scratch: PlantScratch, q: np.ndarray) -> np.ndarray:
        """(3 count,) what the accelerometers read at rest at q: -R_WB^T g."""
        return np.concatenate([-R.T @ self.model.gravity for R in self.rotations(scratch, q)])


class ImuArray(LeafSystem):
    """The ideal signals of the IMUs of ``imu_placements(model)``.

    .. pydrake_system::

        name: ImuArray
        input_ports:
        - state
        - generalized_acceleration
        output_ports:
        - angular_velocity
        - specific_force

    Inputs: the plant's ``state`` [q; qd] and ``generalized_acceleration`` qdd (the plant's port
    of that name). Outputs (3 per IMU, in its segment's frame): ``angular_velocity`` [rad/s]
    (depends on the state only) and ``specific_force`` [m/s^2] (a - g at the IMU's point).
    Feed them to ``SampledSensor``s for rate, latency, noise and quantisation.
    """

    def __init__(self, model: PccModel) -> None:
        LeafSystem.__init__(self)
        require_instance("model", model, PccModel)
        self.kinematics = kin = SensorKinematics(model)
        nq = model.nq
        self._state = self.DeclareVectorInputPort("state", 2 * nq)
        self._qdd = self.DeclareVectorInputPort("generalized_acceleration", nq)
        self._scratch = DeclarePlantScratch(self, kin.plant)
        self.DeclareVectorOutputPort(
            "angular_velocity",
            3 * kin.count,
            lambda c, o: o.SetFromVector(
                kin.gyros(plant_scratch(self._scratch, c), *np.split(self._state.Eval(c), 2))
            ),
            prerequisites_of_calc={self._state.ticket()},
        )
        self.DeclareVectorOutputPort(
            "specific_force",
            3 * kin.count,
            lambda c, o: o.SetFromVector(
                kin.specific_forces(
                    plant_scratch(self._scratch, c),
                    *np.split(self._state.Eval(c), 2),
                    self._qdd.Eval(c),
                )
            ),
        )


__all__ = ["ChainJacobians", "ImuArray", "SensorKinematics", "ImuPlacement", "imu_placements"]
