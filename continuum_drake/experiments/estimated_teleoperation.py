"""Experiment 3 of 2.2.9 (the unknown obstacle) with the slave sensed as the hardware is
(``sensing: estimated``) beside ground truth: the direct channel at 0.1 s and model-mediated
teleoperation at 2 s one-way delay (docs/estimation.md; ``diagrams/estimated_teleoperation.py``).

Experiments 1 and 2 of 2.2.9 are virtual (no slave), so sensing does not enter them.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from continuum_drake.experiments.channels import CONTACT_FORCE, channel_metrics
from continuum_drake.experiments.teleoperation import DISTAL, experiment_config, run_config
from continuum_drake.pcc import PccModel
from continuum_drake.sensing import SENSING, EstimationConfig
from continuum_drake.teleop import CHANNELS, TeleopConfig, TeleopRun
from continuum_drake.validation import require, require_bool, require_fields, require_time

METRICS = (
    "obstacle_direction_error_deg",
    "contact_force_fraction",
    "felt_contact_force_N",
    "stable",
)
"""The compared columns (``experiments.channels.METRICS``)."""


@dataclass
class EstimatedTeleopStudy:
    """The runs: each channel of ``channels`` at the one-way delay [s] of ``delays`` beside it,
    with each ``sensing`` mode, ``duration`` [s] of experiment 3, logged every ``log_period``
    [s], sensed and estimated as ``estimation`` says."""

    channels: list[str] = field(default_factory=lambda: ["direct", "model_mediated"])
    delays: list[float] = field(default_factory=lambda: [0.1, 2.0])
    sensing: list[str] = field(default_factory=lambda: list(SENSING))
    duration: float = 35.0
    log_period: float = 0.01
    seed: int = 0
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    quick: bool = False

    def __post_init__(self):
        require_fields(self)
        if not self.channels or any(c not in CHANNELS for c in self.channels):
            raise ValueError(f"channels must name some of {CHANNELS}, got {self.channels!r:.100}")
        if len(self.delays) != len(self.channels):
            raise ValueError(
                f"delays must give one delay per channel ({len(self.channels)}), got "
                f"{self.delays!r:.100}"
            )
        for k, delay in enumerate(self.delays):
            require(f"delays[{k}]", delay, lambda x: 0 <= x <= 10, "in [0, 10] s")
        if not self.sensing or any(s not in SENSING for s in self.sensing):
            raise ValueError(f"sensing must name some of {SENSING}, got {self.sensing!r:.100}")
        require_time("duration", self.duration)
        require_time("log_period", self.log_period)
        require_bool("quick", self.quick)

    @classmethod
    def quick_study(cls) -> "EstimatedTeleopStudy":
        """The direct channel at 0.1 s for 6 s (the first push into the obstacle)."""
        return cls(channels=["direct"], delays=[0.1], duration=6.0, quick=True)


def case_config(
    study: EstimatedTeleopStudy, channel: str, delay: float, sensing: str
) -> TeleopConfig:
    """Experiment 3's ``TeleopConfig`` for one run of ``study``."""
    return experiment_config(
        "unknown_obstacle",
        delay,
        study.duration,
        study.seed,
        channel=channel,
        log_period=study.log_period,
        sensing=sensing,
        estimation=study.estimation,
    )


def section_moment(model: PccModel, forces: np.ndarray, section: int = DISTAL) -> np.ndarray:
    """(T, 2): a section's contact moment [N m], the mean of its joints' u and v components of
    generalized forces (T, nq): what the environment estimator reads."""
    joints = [j for j in range(model.num_segments) if model.segment_section[j] == section]
    return np.stack(
        [
            forces[:, model.u_index[joints]].mean(axis=1),
            forces[:, model.v_index[joints]].mean(axis=1),
        ],
        axis=1,
    )


def contact_estimate_error(run: TeleopRun) -> float:
    """RMS over the samples in contact (contact force above ``CONTACT_FORCE``) of the distal
    section's estimated contact moment minus the true one, over the true one's peak (NaN
    without contact or estimate)."""
    s = run.signals
    if "estimated_contact_forces" not in s or "slave_contact_forces" not in s:
        return math.nan
    contact = s["contact_force"][:, 0] > CONTACT_FORCE
    true = section_moment(run.model, s["slave_contact_forces"])
    if not contact.any():
        return math.nan
    estimated = section_moment(run.model, s["estimated_contact_forces"])
    error = np.linalg.norm(estimated[contact] - true[contact], axis=1)
    return float(np.sqrt(np.mean(error**2)) / np.linalg.norm(true, axis=1).max())


def state_estimate_error(run: TeleopRun) -> float:
    """RMS error of the estimated q [rad, m] over the run (NaN without an estimate)."""
    s = run.signals
    if "estimated_state" not in s:
        return math.nan
    nq = run.model.nq
    return float(np.sqrt(np.mean((s["estimated_state"][:, :nq] - s["slave_state"][:, :nq]) ** 2)))


def run_case(
    study: EstimatedTeleopStudy, channel: str, delay: float, sensing: str
) -> tuple[dict[str, Any], TeleopRun]:
    """One run: (row of ``METRICS`` with the contact and state estimates' errors, the run)."""
    run = run_config(case_config(study, channel, delay, sensing))
    metrics = channel_metrics(run)
    row = {"channel": channel, "delay_s": delay, "sensing": sensing}
    row.update({name: metrics[name] for name in METRICS})
    row["contact_estimate_error"] = contact_estimate_error(run)
    row["rms_q_estimate_error"] = state_estimate_error(run)
    row["real_time_factor"] = run.real_time_factor
    return row, run


def run_study(
    study: EstimatedTeleopStudy, progress: Optional[Callable[[str], Any]] = None
) -> tuple[list[dict[str, Any]], dict[tuple, TeleopRun]]:
    """Every case with every sensing mode: (rows, {(channel, delay, sensing): run})."""
    rows, runs = [], {}
    for channel, delay in zip(study.channels, study.delays):
        for sensing in study.sensing:
            if progress is not None:
                progress(f"experiment 3, {channel} at {delay:g} s, {sensing} ...")
            row, run = run_case(study, channel, delay, sensing)
            rows.append(row)
            runs[(channel, delay, sensing)] = run
    return rows, runs


__all__ = [
    "METRICS",
    "EstimatedTeleopStudy",
    "case_config",
    "contact_estimate_error",
    "run_case",
    "run_study",
    "section_moment",
    "state_estimate_error",
]
