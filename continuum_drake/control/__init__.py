"""Controllers that use the PCC model (3.5, 5.2; docs/control.md): ``ReactionCancelling``,
``AdaptiveFeedforward``, ``PredictiveController``."""

from continuum_drake.control.actuator_inputs import ActuatorInputs, MuscleInputs
from continuum_drake.control.adaptive import (
    AdaptiveFeedforward,
    AdaptiveFeedforward_,
    AdaptiveParams,
    section_scaled,
)
from continuum_drake.control.predictive import PredictiveController
from continuum_drake.control.reaction_cancelling import ReactionCancelling, ReactionCancelling_

__all__ = [
    "ActuatorInputs",
    "AdaptiveFeedforward",
    "AdaptiveFeedforward_",
    "AdaptiveParams",
    "MuscleInputs",
    "PredictiveController",
    "ReactionCancelling",
    "ReactionCancelling_",
    "section_scaled",
]
