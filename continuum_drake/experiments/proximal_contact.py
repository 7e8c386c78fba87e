"""2.4's unfelt proximal contact (docs/contact.md): the teleoperated OctArm's distal section
sweeps into a box that touches it alone (``contact.BodyContact``), and the contact bends its
proximal section. What does the operator feel on the master's proximal section, through the
direct channel, the model-mediated one (a distal half-plane model), and the model-mediated one
with the proximal model (``network.proximal_model``)?"""

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from continuum_drake.contact import ContactScene, ObstacleConfig
from continuum_drake.experiments.teleoperation import experiment_config, run_config
from continuum_drake.network.proximal_model import ProximalModelParams
from continuum_drake.teleop import TeleopConfig
from continuum_drake.teleop.channels import DirectChannelConfig, ModelMediatedChannelConfig
from continuum_drake.teleop.octarm_slave import slave_model
from continuum_drake.validation import require_choice, require_fields, require_positive

PROXIMAL_CASES = ("direct", "model_mediated", "proximal_model")
"""The channels compared: direct, model-mediated, and model-mediated with the proximal model."""

PROXIMAL, DISTAL = 0, 2


@dataclass
class ProximalContactStudy:
    """Settings of ``run_proximal_contact``."""

    cases: list[str] = field(default_factory=lambda: list(PROXIMAL_CASES))
    delay: float = 0.1
    """One-way delay [s] of both links."""
    duration: float = 11.0
    """Simulated time [s]: experiment 3's sweep of the distal section (8 s a turn, from 2 s)."""
    gap: float = 0.005
    """The box's face beside the straight distal section's surface [m]."""
    proximal_model: ProximalModelParams = field(default_factory=ProximalModelParams)
    quick: bool = False

    def __post_init__(self) -> None:
        require_fields(self)
        if not self.cases:
            raise ValueError(f"cases must name at least one of {PROXIMAL_CASES}")
        for case in self.cases:
            require_choice("cases", case, PROXIMAL_CASES)
        require_positive("duration", self.duration)
        require_positive("gap", self.gap)
        if self.delay < 0:
            raise ValueError(f"delay must be >= 0 [s], got {self.delay}")

    @classmethod
    def quick_study(cls) -> "ProximalContactStudy":
        """The three cases over the first half-turn (6 s)."""
        return cls(duration=6.0, quick=True)


def distal_box_scene(config: TeleopConfig, gap: float = 0.005) -> ContactScene:
    """A frictionless box beside the distal section only: its face ``gap`` [m] from the straight
    distal section's surface at +x (where bending v > 0 takes it), from the distal section's
    base to past its tip; the proximal and middle sections never reach it."""
    model = slave_model(config)
    lengths = [s.length for s in model.sections]
    base = sum(lengths[:DISTAL])
    radius = float(model.segment_radius[-1])
    height = lengths[DISTAL] + 0.2
    box = ObstacleConfig(
        "distal_box",
        "box",
        [0.2, 0.4, height],
        position=[radius + gap + 0.1, 0.0, base + 0.02 + height / 2],
        friction=0.0,
    )
    return ContactScene([box])


def proximal_contact_config(case: str, study: ProximalContactStudy) -> TeleopConfig:
    """Experiment 3's operator (the distal section swept at 0.6 rad, alternating) with the box
    of ``distal_box_scene`` instead of its plane, over the channel of ``case``."""
    require_choice("case", case, PROXIMAL_CASES)
    base = experiment_config("unknown_obstacle", study.delay, study.duration)
    if case == "direct":
        channel = DirectChannelConfig()
    else:
        channel = ModelMediatedChannelConfig(
            proximal_model=study.proximal_model if case == "proximal_model" else None
        )
    config = replace(base, surface=None, channel=channel)
    return replace(config, body_contact=distal_box_scene(config, study.gap))


def run_proximal_contact(case: str, study: ProximalContactStudy) -> dict[str, Any]:
    """One case of the study. Returns {"times" [s], "proximal_deflection" (T) [rad] (the slave's
    proximal section's reached minus commanded bends, their norm), "felt_proximal" (T) [N]
    (the norm of the master's proximal cable forces less their value at rest), "felt_distal"
    (T) [N] (the same for the distal cables), "contact_force" (T) [N], and the summary:
    "max_proximal_deflection_rad", "max_felt_proximal_N", "max_felt_distal_N",
    "felt_proximal_per_rad" (the felt proximal force per radian of proximal deflection, by least
    squares over the contact), "felt_proximal_lag_s" (the lag that best aligns the felt proximal
    force with the deflection; positive: felt after), "real_time_factor"}."""
    run = run_config(proximal_contact_config(case, study))
    s, t = run.signals, run.times
    k = 3 * PROXIMAL
    deflection = np.linalg.norm(
        s["slave_section_bends"][:, k : k + 2] - s["slave_command"][:, k : k + 2], axis=1
    )
    forces = s["cable_forces"] - s["cable_forces"][:1]
    felt_proximal = np.linalg.norm(forces[:, 0:3], axis=1)
    felt_distal = np.linalg.norm(forces[:, 6:9], axis=1)
    contact = s["contact_force"][:, 0]
    touching = contact > 0.05
    fit = (
        float(
            felt_proximal[touching]
            @ deflection[touching]
            / (deflection[touching] @ deflection[touching])
        )
        if touching.any() and deflection[touching].any()
        else 0.0
    )
    return {
        "times": t,
        "proximal_deflection": deflection,
        "felt_proximal": felt_proximal,
        "felt_distal": felt_distal,
        "contact_force": contact,
        "max_proximal_deflection_rad": float(deflection.max()),
        "max_felt_proximal_N": float(felt_proximal.max()),
        "max_felt_distal_N": float(felt_distal.max()),
        "felt_proximal_per_rad": fit,
        "felt_proximal_lag_s": best_lag(t, deflection, felt_proximal),
        "real_time_factor": run.real_time_factor,
    }


def best_lag(
    times: np.ndarray, cause: np.ndarray, effect: np.ndarray, window: float = 0.5
) -> float:
    """The shift [s] within +-``window`` of ``effect`` behind ``cause`` that correlates them
    best (positive: ``effect`` comes later); 0 when either is flat."""
    if np.ptp(cause) == 0 or np.ptp(effect) == 0:
        return 0.0
    dt = times[1] - times[0]
    best, lag = -np.inf, 0.0
    for shift in range(-int(window / dt), int(window / dt) + 1):
        a = cause[: len(cause) - shift] if shift >= 0 else cause[-shift:]
        b = effect[shift:] if shift >= 0 else effect[: len(effect) + shift]
        score = np.corrcoef(a, b)[0, 1]
        if score > best:
            best, lag = score, shift * dt
    return float(lag)


__all__ = [
    "PROXIMAL_CASES",
    "ProximalContactStudy",
    "best_lag",
    "distal_box_scene",
    "proximal_contact_config",
    "run_proximal_contact",
]
