"""End-effector tracking in the camera frame (4.2.5).

``IdealCamera`` projects the true tip into the camera frame (with optional seeded noise and a
field of view outside which it reports no measurement, NaN). The camera pose used by the KMF
experiments is ``KMF_CAMERA``: it puts the dissertation's paths (given in the Kinect's frame) in
the hanging OctArm's workspace.
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

# Camera frame C in the arm's base frame B: base x = camera x, base y = camera z + 0.85 m,
# base z (down, along the hanging arm) = 1.45 m - camera y. The 4.2.5 line
# (-0.2..0.2, 0.95, -0.85) then lies 0.50 m below the base, in the base x-z plane.
KMF_CAMERA = RigidTransform(RotationMatrix(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])),
                            [0.0, 0.85, 1.45])
"""X_BC: pose of the camera in the arm's base frame."""


class IdealCamera(LeafSystem):
    """Tip position in the camera frame, from the plant's ``tip_position`` (base frame).

    .. pydrake_system::

        name: IdealCamera
        input_ports:
        - tip_position
        output_ports:
        - measured_position

    ``measured_position`` (3) [m] = X_CB p_tip (+ noise, standard deviation ``noise`` [m]),
    or NaN when the tip is farther than ``max_range`` [m] from the camera (out of view).
    Sampled every 1/rate s (seeded noise per sample).
    """

    def __init__(self, X_BC=KMF_CAMERA, noise=0.0, max_range=5.0, rate=30.0, seed=0):
        super().__init__()
        if noise < 0 or max_range <= 0 or rate <= 0:
            raise ValueError("need noise >= 0, max_range > 0 and rate > 0")
        self.X_CB = X_BC.inverse()
        self.noise, self.max_range, self.seed = float(noise), float(max_range), int(seed)
        self._tip = self.DeclareVectorInputPort("tip_position", 3)
        measured = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
        self.DeclareStateOutputPort("measured_position", measured)

    def measure(self, p_base, sample=0):
        p = self.X_CB.multiply(np.asarray(p_base, dtype=float))
        if np.linalg.norm(p) > self.max_range:
            return np.full(3, np.nan)
        if self.noise > 0:
            p = p + np.random.default_rng([self.seed, sample]).normal(0.0, self.noise, 3)
        return p

    def _update(self, context, discrete_state):
        sample = int(round(context.get_time() * 1e3))
        discrete_state.get_mutable_vector(0).SetFromVector(self.measure(self._tip.Eval(context), sample))
