"""Stability of the teleoperation loop against delay: ``direct`` linearises the sampled-data loop
of the direct and wave channels as a periodic linear system (delay-stability maps, the AutoDiffXd
check); ``model_mediated`` does the same for the model-mediated channel at a contact (the
critical drift gain)."""

from continuum_drake.analysis.direct import (
    SEEDED_BLOCKS,
    SHARED_BLOCKS,
    LinearTeleoperation,
    SweepError,
    analysis_config,
    critical_value,
    delay_stability_map,
    diagram_jacobian,
    envelope,
    jacobian_mismatch,
    linear_jacobian,
    linear_response,
    linearize_teleoperation,
    measured_growth_rate,
    simulate_perturbation,
    stability_point,
    validate_point,
)
from continuum_drake.analysis.model_mediated import (
    ContactPoint,
    critical_drift_gain,
    drift_stability_map,
    linearize_model_mediated,
    measure_contact_point,
)

__all__ = [
    "SEEDED_BLOCKS",
    "SHARED_BLOCKS",
    "ContactPoint",
    "LinearTeleoperation",
    "SweepError",
    "analysis_config",
    "critical_drift_gain",
    "critical_value",
    "delay_stability_map",
    "diagram_jacobian",
    "drift_stability_map",
    "envelope",
    "jacobian_mismatch",
    "linear_jacobian",
    "linear_response",
    "linearize_model_mediated",
    "linearize_teleoperation",
    "measure_contact_point",
    "measured_growth_rate",
    "simulate_perturbation",
    "stability_point",
    "validate_point",
]
