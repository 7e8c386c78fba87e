"""2.4's unfelt proximal contact (docs/contact.md): the teleoperated OctArm's operator presses
its distal section into a box that touches it alone (``contact.BodyContact``), and the contact
bends its proximal section. What does the operator feel on the master's proximal section,
through the direct channel, the model-mediated one (a distal half-plane model), and the
model-mediated one with the proximal model (``network.proximal_model``)?"""

from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np

from continuum_drake.contact import ContactScene, ObstacleConfig
from continuum_drake.experiments.teleoperation import experiment_config, run_config
from continuum_drake.network.proximal_model import ProximalModelParams
from continuum_drake.teleop import SweepIntent, TeleopConfig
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
    theta: float = 0.6
    """How far the operator bends the distal section towards the box [rad] (v)."""
    press_start: float = 1.0
    """The press starts then [s]..."""
    ramp: float = 2.0
    """... and reaches ``theta`` this much later [s] (an ease-in), then holds."""
    duration: float = 6.0
    """Simulated time [s]."""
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
        for name in ("theta", "press_start", "ramp", "duration"):
            require_positive(name, getattr(self, name))
        require_positive("gap", self.gap)
        if self.delay < 0:
            raise ValueError(f"delay must be >= 0 [s], got {self.delay}")

    @classmethod
    def quick_study(cls) -> "ProximalContactStudy":
        """The three cases, the press held for 1 s (4 s)."""
        return cls(duration=4.0, quick=True)


def distal_box_scene(config: TeleopConfig, gap: float = 0.005) -> ContactScene:
    """A frictionless box beside the distal section only: its face ``gap`` [m] from the straight
    distal section's surface at +x (where bending v > 0 takes it), from 6 cm above the distal
    section's base (clear of the middle section's rounded end) to past its tip; the proximal
    and middle sections never reach it."""
    model = slave_model(config)
    lengths = [s.length for s in model.sections]
    base = sum(lengths[:DISTAL])
    radius = float(model.segment_radius[-1])
    height = lengths[DISTAL] + 0.2
    box = ObstacleConfig(
        "distal_box",
        "box",
        [0.2, 0.4, height],
        position=[radius + gap + 0.1, 0.0, base + 0.06 + height / 2],
        friction=0.0,
    )
    return ContactScene([box])


def proximal_contact_config(case: str, study: ProximalContactStudy) -> TeleopConfig:
    """Experiment 3's loop with the box of ``distal_box_scene`` instead of its plane, the
    operator pressing the distal section towards it (``SweepIntent`` at a fixed direction:
    ``theta`` along v after ``ramp``), over the channel of ``case``."""
    require_choice("case", case, PROXIMAL_CASES)
    base = experiment_config("unknown_obstacle", study.delay, study.duration)
    if case == "direct":
        channel = DirectChannelConfig()
    else:
        channel = ModelMediatedChannelConfig(
            proximal_model=study.proximal_model if case == "proximal_model" else None
        )
    press = SweepIntent(
        DISTAL, theta=study.theta, period=1e6, start=study.press_start, ramp=study.ramp
    )
    config = replace(
        base, experiment="proximal_contact", surface=None, channel=channel, intent=press
    )
    return replace(config, body_contact=distal_box_scene(config, study.gap))


def run_proximal_contact(case: str, study: ProximalContactStudy) -> dict[str, Any]:
    """One case of the study. Returns {"times" [s], "proximal_deflection" (T) [rad] (the slave's
    proximal section's reached minus commanded bends, their norm), "felt_proximal" (T) [N]
    (the norm of the master's proximal cable forces less their value at rest), "felt_distal"
    (T) [N] (the same for the distal cables), "contact_force" (T) [N], and the summary:
    "max_proximal_deflection_rad", "max_felt_proximal_N", "max_felt_distal_N",
    "felt_proximal_per_rad" (the felt proximal force per radian of proximal deflection, by least
    squares over the contact), "felt_proximal_lag_s" (``onset_lag``: when the felt proximal force
    first reaches half its largest value, less when the deflection first does; positive: felt
    after; None: never felt), "real_time_factor"}."""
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
        "felt_proximal_lag_s": onset_lag(t, deflection, felt_proximal),
        "real_time_factor": run.real_time_factor,
    }


def onset_lag(
    times: np.ndarray, cause: np.ndarray, effect: np.ndarray, fraction: float = 0.5
) -> Optional[float]:
    """When ``effect`` first reaches ``fraction`` of its largest value, less when ``cause`` first
    does [s] (positive: the effect comes later); None when either never rises above zero."""
    if cause.max() <= 0 or effect.max() <= 0:
        return None
    first = [times[np.argmax(x >= fraction * x.max())] for x in (cause, effect)]
    return float(first[1] - first[0])


__all__ = [
    "PROXIMAL_CASES",
    "ProximalContactStudy",
    "onset_lag",
    "distal_box_scene",
    "proximal_contact_config",
    "run_proximal_contact",
]
