"""``TipForce``: a force at the PCC robot's tip, from a start time on, as the generalized force
J_tip(q)^T F for the plant's ``external_forces`` (the loads of the tendon experiments,
docs/tendons.md)."""

import sys

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from continuum_drake._scalar import SYSTEM_SCALARS, ScalarVector, all_finite, values
from continuum_drake.errors import system_error
from continuum_drake.linalg import cross
from continuum_drake.pcc.model import MAX_MAGNITUDE, SLIDE, PccModel
from continuum_drake.validation import require_time, require_vector


def tip_jacobian(model: PccModel, q: ScalarVector) -> np.ndarray:
    """(3, nq) d tip_position / d q [m/rad, m/m] (any scalar type)."""
    chain = model._chain(q)
    tip = chain["origin"][-1]
    axes, origins = chain["axes"], chain["origins"]
    columns = [
        axes[f] if kind == SLIDE else cross(axes[f], tip - origins[f])
        for f, kind in enumerate(model.full_kind)
    ]
    return np.array(columns).T @ model.B


@TemplateSystem.define("TipForce_", scope=sys.modules[__name__], T_list=SYSTEM_SCALARS)
def TipForce_(T: type) -> type:
    class Impl(LeafSystem_[T]):
        """A constant force ``force`` [N] (base frame) at the tip from ``start_time`` [s] on.

        .. pydrake_system::

            name: TipForce
            input_ports:
            - state
            output_ports:
            - generalized_force

        Output: J_tip(q)^T force (nq) [N m, N] from the state [q; qd], zero before
        ``start_time``. A non-finite state raises ``SimulationError`` naming the port."""

        def _construct(
            self, model: PccModel, force=(0.0, 0.0, 0.0), start_time=0.0, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            self.model = model
            self.force = require_vector("force", force, 3, accepted="a finite 3-vector [N]")
            self.start_time = require_time("start_time", start_time, zero=True)
            self._state = self.DeclareVectorInputPort("state", 2 * model.nq)
            self.DeclareVectorOutputPort("generalized_force", model.nq, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.force, other.start_time, converter=converter)

        def _calc(self, context, output):
            if context.get_time() < self.start_time:
                output.SetFromVector(np.zeros(self.model.nq))
                return
            x = self._state.Eval(context)
            if not all_finite(x) or np.abs(values(x)).max() > MAX_MAGNITUDE:
                raise system_error(self, "input 'state' is not finite (or beyond range)", context)
            q = x[: self.model.nq]
            output.SetFromVector(tip_jacobian(self.model, q).T @ self.force)

    return Impl


TipForce = TipForce_[None]

__all__ = ["TipForce", "TipForce_", "tip_jacobian"]
