"""Direct, wave and model-mediated channels side by side in experiment 3 (2.2.9.3), the study of
``diagrams/channels.py``; and what model mediation gets wrong (an obstacle that moves, a second
one that appears).

Every metric pairs what the operator feels with what caused it: the direct and wave channels
report a contact a one-way delay after it happens and answer the command sent a round trip
earlier; the model-mediated master renders the model where the master is now, a one-way delay
before the slave gets there (``teleoperation.felt_force_lag``).
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np

from continuum_drake.experiments.teleoperation import (
    DISTAL,
    SWEEP_PERIOD,
    experiment_config,
    felt_force_lag,
    felt_forces,
    run_config,
    shifted,
    true_obstacle_direction,
)
from continuum_drake.params import HAPTOCT
from continuum_drake.slave import SurfaceParams
from continuum_drake.teleop import CHANNELS, TeleopConfig, TeleopRun
from continuum_drake.validation import (
    require,
    require_fields,
    require_nonnegative,
    require_positive,
)

METRICS = (
    "felt_contact_force_N",
    "felt_contact_stiffness_N_per_m",
    "free_space_felt_inertia_kg_m2",
    "position_drift_rad",
    "obstacle_direction_error_deg",
    "contact_force_fraction",
    "stable",
)
"""The comparison's columns: the largest felt cable force while the slave touches [N per
cable]; the felt contact stiffness [N/m of master cable]; the extra inertia felt in free space
about the distal section's bending axes [kg m^2]; the RMS distal bend mismatch between the slave
and the command it was sent, in free space [rad]; the obstacle direction error [deg]; the
fraction of felt force delivered while the slave touches; and whether the run stayed bounded."""


def _samples(result, seconds):
    period = result.times[1] - result.times[0] if len(result.times) > 1 else 1.0
    return int(round(seconds / period))


CONTACT_FORCE = 0.1
"""Slave contact force [N] above which the slave touches (the plane through the straight
backbone grazes it at rest)."""


def runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample indices of every run of True in the boolean array ``mask``."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def contact_mask(result: TeleopRun) -> np.ndarray:
    """Samples whose felt force answers a slave contact of more than ``CONTACT_FORCE`` (the
    contact shifted by ``felt_force_lag``)."""
    return (
        shifted(result.signals["contact_force"][:, 0], _samples(result, felt_force_lag(result)))
        > CONTACT_FORCE
    )


def felt_contact_stiffness(result: TeleopRun) -> float:
    """Felt stiffness [N/m of master cable]: for each felt contact (a run of samples in which the
    summed felt force of the distal cables exceeds 10% of the run's largest, during which the
    slave touches, ``contact_mask``), the median over its unsaturated samples (below 90% of the
    largest force) of the force's rise since the contact began over the master's push into the
    obstacle since then (its distal bend along the obstacle's normal, in the configuration that
    caused the force; pushes of more than 1e-5 rad), divided by the device's cable offset (cable
    length per radian of bend); the median over felt contacts. NaN without one."""
    forces = felt_forces(result)[:, 3 * DISTAL : 3 * DISTAL + 3].sum(axis=1)
    lag = (
        0
        if result.config.channel.renders_locally
        else _samples(
            result, result.config.master_to_slave.delay + result.config.slave_to_master.delay
        )
    )
    normal = true_obstacle_direction(result.config.experiment)
    depth = (
        shifted(result.signals["master_configuration"][:, 3 * DISTAL : 3 * DISTAL + 2], lag)
        @ normal
    )
    peak = forces.max()
    if peak <= 0:
        return math.nan
    felt, contact = forces > 0.1 * peak, contact_mask(result)
    stiffness = []
    for k, j in runs_of(felt):
        episode = np.arange(k, j + 1)
        pushed = depth[episode] - depth[k]
        use = (forces[episode] < 0.9 * peak) & (pushed > 1e-5)
        if contact[episode].any() and use.any():
            rise = forces[episode][use] - forces[k]
            stiffness.append(float(np.median(rise / pushed[use])) / HAPTOCT.cable_offset)
    return float(np.median(stiffness)) if stiffness else math.nan


def free_space_felt_inertia(result: TeleopRun) -> float:
    """Extra inertia felt about the distal bending axes in free space [kg m^2]: the least-squares
    coefficient of the master's bending accelerations in the hand's bending moments (with the
    rates and a constant beside them), minus the device's own bend inertia, over samples where
    neither the slave touches nor its contact is felt."""
    s = result.signals
    period = result.times[1] - result.times[0]
    velocity = s["master_velocity"][:, 3 * DISTAL : 3 * DISTAL + 2]
    acceleration = np.gradient(velocity, period, axis=0)
    moment = s["hand_force"][:, 3 * DISTAL : 3 * DISTAL + 2]
    intent = result.config.intent
    started = result.times > getattr(intent, "start", 0.0) + getattr(intent, "ramp", 0.0)
    free = ~contact_mask(result) & ~(s["contact_force"][:, 0] > CONTACT_FORCE) & started
    if free.sum() < 10:
        return math.nan
    A = np.column_stack(
        [acceleration[free].ravel(), velocity[free].ravel(), np.ones(2 * int(free.sum()))]
    )
    coefficients = np.linalg.lstsq(A, moment[free].ravel(), rcond=None)[0]
    return float(coefficients[0] - result.config.device.bend_inertia)


def position_drift(result: TeleopRun) -> float:
    """RMS over free-space samples of the distal (U, V) mismatch [rad] between the slave and the
    command it was sent (the master's, a one-way delay earlier)."""
    s = result.signals
    lag = _samples(result, result.config.master_to_slave.delay)
    commanded = (
        shifted(s["master_command"][:, 3 * DISTAL : 3 * DISTAL + 2], lag)
        if "master_command" in s
        else shifted(s["master_configuration"][:, 3 * DISTAL : 3 * DISTAL + 2], lag)
    )
    reached = s["slave_section_bends"][:, 3 * DISTAL : 3 * DISTAL + 2]
    free = s["contact_force"][:, 0] <= CONTACT_FORCE
    mismatch = np.linalg.norm(reached - commanded, axis=1)[free]
    return float(np.sqrt(np.mean(mismatch**2))) if mismatch.size else math.nan


def channel_metrics(result: TeleopRun) -> dict[str, float | bool]:
    """``METRICS`` of one experiment-3 run."""
    summary = result.summary
    forces = felt_forces(result)
    contact = contact_mask(result)
    finite = bool(summary["finite"])
    bounded = finite and float(np.abs(result.signals["master_velocity"]).max()) < 50.0
    return {
        "felt_contact_force_N": float(forces[contact].max()) if contact.any() else 0.0,
        "felt_contact_stiffness_N_per_m": felt_contact_stiffness(result),
        "free_space_felt_inertia_kg_m2": free_space_felt_inertia(result),
        "position_drift_rad": position_drift(result),
        "obstacle_direction_error_deg": summary.get("obstacle_direction_error_deg", math.nan),
        "contact_force_fraction": summary.get("contact_force_fraction", math.nan),
        "stable": bounded,
    }


@dataclass
class ChannelStudy:
    """The runs of ``diagrams/channels.py`` (defaults: the full study)."""

    channels: list[str] = field(default_factory=lambda: list(CHANNELS))
    delays: list[float] = field(default_factory=lambda: [0.1, 0.5, 2.0])
    """One-way delays [s]."""
    jitter: float = 0.05
    """Each delay is also run with this much jitter on both links [s] (0: no second row)."""
    duration: float = 35.0
    """Simulated time of each run [s] (experiment 3's four sweeps)."""
    seed: int = 0
    log_period: float = 0.002
    """Logging period [s]: fine enough to see a stiff wall's force rise (its 10-90% rise takes
    about 10 ms under the renderer's force-step limit)."""
    failure_duration: float = 30.0
    """Simulated time of the moving and appearing obstacle runs [s]."""
    failure_delay: float = 0.5
    """One-way delay of those runs [s]."""
    change_time: float = 14.0
    """When the obstacle moves or the second appears [s] (after the first model has formed)."""
    update_gains: list[float] = field(default_factory=lambda: [0.1, 0.5, 5.0])
    """Model-update gains of the stability check: ``RendererParams.offset_rate`` [rad/s]."""
    update_rates: list[float] = field(default_factory=lambda: [5.0, 26.0, 100.0])
    """Model-update rates of the stability check: the slave-to-master link's rate [Hz]."""
    update_duration: float = 20.0
    """Simulated time of each stability-check run [s]."""
    quick: bool = False

    def __post_init__(self):
        require_fields(self)
        if not self.channels or any(c not in CHANNELS for c in self.channels):
            raise ValueError(f"channels must name some of {CHANNELS}, got {self.channels!r:.100}")
        if not self.delays:
            raise ValueError("delays must hold at least one delay [s]")
        for k, d in enumerate(self.delays):
            require(f"delays[{k}]", d, lambda x: x >= 0, "a finite number >= 0 [s]")
        require_nonnegative("jitter", self.jitter)
        require_positive("duration", self.duration)
        require_positive("log_period", self.log_period)
        require_positive("failure_duration", self.failure_duration)
        require_nonnegative("failure_delay", self.failure_delay)
        for name in ("update_gains", "update_rates"):
            if not getattr(self, name):
                raise ValueError(f"{name} must hold at least one value")
            for k, x in enumerate(getattr(self, name)):
                require_positive(f"{name}[{k}]", x)
        require_positive("update_duration", self.update_duration)
        require(
            "change_time",
            self.change_time,
            lambda x: 0 < x < self.failure_duration,
            f"a time in (0, failure_duration={self.failure_duration}) [s]",
        )

    @classmethod
    def quick_study(cls) -> "ChannelStudy":
        return cls(
            delays=[0.5],
            jitter=0.0,
            duration=10.0,
            failure_duration=12.0,
            change_time=7.0,
            update_gains=[0.5, 5.0],
            update_rates=[26.0],
            update_duration=6.0,
            quick=True,
        )

    def cases(self) -> list[tuple[str, float, float]]:
        """(channel, delay, jitter) of every run, in order."""
        jitters = [0.0] + ([self.jitter] if self.jitter > 0 else [])
        return [(c, d, j) for d in self.delays for j in jitters for c in self.channels]


def case_config(study: ChannelStudy, channel: str, delay: float, jitter: float) -> TeleopConfig:
    """Experiment 3's ``TeleopConfig`` for one case of ``study``."""
    config = experiment_config(
        "unknown_obstacle",
        delay,
        study.duration,
        study.seed,
        channel=channel,
        log_period=study.log_period,
    )
    if jitter > 0:
        config = replace(
            config,
            master_to_slave=replace(config.master_to_slave, jitter=jitter),
            slave_to_master=replace(config.slave_to_master, jitter=jitter),
        )
    return config


def run_channel_case(
    study: ChannelStudy, channel: str, delay: float, jitter: float
) -> tuple[dict[str, float | bool], TeleopRun]:
    """One case: (metrics, the run)."""
    result = run_config(case_config(study, channel, delay, jitter))
    return channel_metrics(result), result


# --------------------------------------------------------------------------- model-update stability
def chatter(result: TeleopRun) -> float:
    """RMS change of the largest felt cable force between logged samples while the slave
    touches [N]: a limit cycle of the model updates would show as a large value."""
    forces = felt_forces(result).max(axis=1)
    contact = contact_mask(result)
    steps = np.diff(forces)[contact[1:] & contact[:-1]]
    return float(np.sqrt(np.mean(steps**2))) if steps.size else 0.0


def update_stability(
    study: ChannelStudy, progress: Optional[Callable[[int, int, dict[str, Any]], Any]] = None
) -> list[dict[str, Any]]:
    """The nonlinear check of the model-update loop: experiment 3, model-mediated, for every
    delay of ``study.delays``, model-update gain (``update_gains``) and rate (``update_rates``).
    Returns rows of (delay [s], gain [rad/s], rate [Hz], stable, chatter [N], direction error
    [deg])."""
    rows = []
    total = len(study.delays) * len(study.update_gains) * len(study.update_rates)
    for delay in study.delays:
        for gain in study.update_gains:
            for rate in study.update_rates:
                config = experiment_config(
                    "unknown_obstacle",
                    delay,
                    study.update_duration,
                    study.seed,
                    channel="model_mediated",
                    log_period=study.log_period,
                )
                channel = replace(
                    config.channel,
                    model_renderer=replace(config.channel.model_renderer, offset_rate=gain),
                )
                config = replace(
                    config,
                    channel=channel,
                    slave_to_master=replace(config.slave_to_master, rate=rate),
                )
                result = run_config(config)
                metrics = channel_metrics(result)
                rows.append(
                    {
                        "delay_s": delay,
                        "update_gain_rad_per_s": gain,
                        "update_rate_Hz": rate,
                        "stable": metrics["stable"],
                        "chatter_N": chatter(result),
                        "obstacle_direction_error_deg": metrics["obstacle_direction_error_deg"],
                    }
                )
                if progress is not None:
                    progress(len(rows), total, rows[-1])
    return rows


# ----------------------------------------------------------------------------- failure modes
FAILURES = ("moving_obstacle", "second_obstacle")
"""What model mediation gets wrong: the plane recedes by 5 cm at ``ChannelStudy.change_time``
(the model's wall is then too near), or a second plane, across the other bending axis, appears
then."""


def failure_config(
    study: ChannelStudy, failure: str, channel: str = "model_mediated"
) -> TeleopConfig:
    """Experiment 3 with the obstacle moving away, or a second one appearing, at
    ``study.change_time``."""
    base = experiment_config(
        "unknown_obstacle", study.failure_delay, study.failure_duration, study.seed, channel=channel
    )
    if failure == "moving_obstacle":
        change = study.change_time
        surfaces = [
            replace(base.surface, until=change),
            SurfaceParams(point=[0.05, 0.0, 0.0], normal=[-1.0, 0.0, 0.0], since=change),
        ]
    elif failure == "second_obstacle":
        surfaces = [
            base.surface,
            SurfaceParams(point=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0], since=study.change_time),
        ]
    else:
        raise ValueError(f"failure must be one of {FAILURES}, got {failure!r:.100}")
    return replace(base, surface=surfaces[0], extra_surfaces=surfaces[1:])


def wrong_feel_runs(
    result: TeleopRun, tolerance: float = 0.5, min_run: float = 0.25
) -> list[tuple[float, float, float]]:
    """[(start, end, largest force error [N])]: the runs of at least ``min_run`` [s] in which
    the operator feels a wall the slave does not touch (a phantom: more than ``tolerance`` N on
    a cable without slave contact) or does not feel one it touches (the error then ``tolerance``
    minus the felt force), pairing felt force and contact by ``contact_mask``."""
    forces = felt_forces(result).max(axis=1)
    contact = contact_mask(result)
    wrong = (forces > tolerance) != contact
    error = np.where(contact, np.maximum(0.0, tolerance - forces), forces)
    t = result.times
    return [
        (float(t[k]), float(t[j]), float(error[k : j + 1].max()))
        for k, j in runs_of(wrong)
        if t[j] - t[k] >= min_run
    ]


def felt_model_recovery(
    result: TeleopRun, change_time: float, tolerance: float = 0.5, min_run: float = 0.25
) -> tuple[float, float]:
    """After ``change_time`` [s]: (seconds until the felt model is right again: the end of the last
    ``wrong_feel_runs`` run that starts within one sweep period (``SWEEP_PERIOD``: every
    direction visited once) after the change, 0 without one; the largest force error in those
    runs [N per cable])."""
    runs = [
        r
        for r in wrong_feel_runs(result, tolerance, min_run)
        if change_time <= r[0] < change_time + SWEEP_PERIOD
    ]
    if not runs:
        return 0.0, 0.0
    return runs[-1][1] - change_time, max(r[2] for r in runs)


__all__ = [
    "METRICS",
    "FAILURES",
    "ChannelStudy",
    "channel_metrics",
    "case_config",
    "run_channel_case",
    "failure_config",
    "felt_model_recovery",
    "wrong_feel_runs",
    "update_stability",
    "chatter",
    "felt_contact_stiffness",
    "free_space_felt_inertia",
    "position_drift",
    "contact_mask",
]
