"""Experiments 1-3 of 2.2.9 on the Fig. 2.7 loop (``continuum_drake.teleop``) and their metrics."""

from collections.abc import Callable
from dataclasses import replace
from typing import Any, Optional

import numpy as np

from continuum_drake.haptoct import Bound, ImpedanceParams
from continuum_drake.network import LinkParams
from continuum_drake.slave import SurfaceParams
from continuum_drake.teleop import (
    ExtensionIntent,
    SweepIntent,
    TeleopConfig,
    TeleopRun,
    channel_config,
    simulate_teleoperation,
)
from continuum_drake.validation import (
    require_choice,
    require_int,
    require_nonnegative,
    require_positive,
)

EXPERIMENTS = ("max_length", "known_obstacle", "unknown_obstacle")
DISTAL = 2
"""Index of the distal section, the one the experiments move."""
SWEEP_PERIOD = 8.0
"""Period of one sweep of the distal section through all directions in experiment 3 [s]."""

TeleopResult = TeleopRun
"""A finished experiment run (``TeleopRun`` with ``summary`` filled)."""


def experiment_config(
    experiment: str,
    one_way_delay: float = 0.0,
    duration: Optional[float] = None,
    seed: int = 0,
    **changes: Any,
) -> TeleopConfig:
    """The ``TeleopConfig`` of one of 2.2.9's experiments (see ``EXPERIMENTS``) over links with
    ``one_way_delay`` [s] each way (the slave's watchdog allows for it: ``TeleopConfig.
    slave_watchdog_timeout``); ``changes`` replace fields of the result, ``channel`` given as a
    channel configuration or the name of one (``teleop.CHANNELS``, its defaults)."""
    require_choice("experiment", experiment, EXPERIMENTS)
    require_nonnegative("one_way_delay", one_way_delay)
    require_int("seed", seed)
    if duration is not None:
        require_positive("duration", duration)
    links = dict(
        master_to_slave=LinkParams(delay=one_way_delay, seed=seed),
        slave_to_master=LinkParams(delay=one_way_delay, seed=seed + 1),
    )
    if "channel" in changes:
        changes["channel"] = channel_config(changes["channel"])
    if experiment == "max_length":
        # 2.2.9.1: l_max = 13 cm on the distal cables; extend past it with a slight bend.
        config = TeleopConfig(
            experiment=experiment,
            duration=10.0 if duration is None else duration,
            with_slave=False,
            impedance=ImpedanceParams(l_max=[0.20, 0.20, 0.13], C_max=400.0),
            intent=ExtensionIntent(DISTAL, target=0.175, bend=0.06, start=1.0, duration=6.0),
            **links,
        )
    elif experiment == "known_obstacle":
        # 2.2.9.2: positive u of the distal section forbidden; sweep all directions twice.
        config = TeleopConfig(
            experiment=experiment,
            duration=12.0 if duration is None else duration,
            with_slave=False,
            impedance=ImpedanceParams(bounds=[Bound(DISTAL, "u", 0.0, +1, gain=20.0)]),
            intent=SweepIntent(DISTAL, theta=0.6, period=5.0, start=1.0),
            **links,
        )
    else:
        # 2.2.9.3: the slave lies against a plane containing its straight backbone; bending
        # towards +x (v > 0) is blocked. Four sweeps of the distal section.
        config = TeleopConfig(
            experiment=experiment,
            duration=2.0 + 4 * SWEEP_PERIOD + 1.0 if duration is None else duration,
            surface=SurfaceParams(point=[0.0, 0.0, 0.0], normal=[-1.0, 0.0, 0.0]),
            impedance=ImpedanceParams(error_deadband=3e-4),
            intent=SweepIntent(DISTAL, theta=0.6, period=SWEEP_PERIOD, start=2.0, alternate=True),
            **links,
        )
    return replace(config, **changes) if changes else config


def run_config(
    config: TeleopConfig, progress: Optional[Callable[[float, float], Any]] = None
) -> TeleopRun:
    """Simulate a ``TeleopConfig`` and fill its ``summary``; returns ``TeleopResult``."""
    result = simulate_teleoperation(config, progress=progress)
    result.summary = summarize(result)
    return result


def run_teleoperation(
    experiment: str,
    one_way_delay: float = 0.0,
    duration: Optional[float] = None,
    seed: int = 0,
    progress: Optional[Callable[[float, float], Any]] = None,
    **changes: Any,
) -> TeleopRun:
    """Run one of ``EXPERIMENTS``; returns a ``TeleopResult`` with ``summary``."""
    return run_config(
        experiment_config(experiment, one_way_delay, duration, seed, **changes), progress
    )


def bending_direction(u: float | np.ndarray, v: float | np.ndarray) -> float | np.ndarray:
    """Allen bending direction phi = atan2(-u, v) [rad] (Table 2.1)."""
    return np.arctan2(-u, v)


def true_obstacle_direction(experiment: str) -> np.ndarray:
    """(u, v) unit direction of the obstacle's normal in the master's distal bending plane."""
    return np.array([1.0, 0.0]) if experiment == "known_obstacle" else np.array([0.0, 1.0])


def felt_forces(result: TeleopRun) -> np.ndarray:
    """The cable forces the operator feels [N] (T, 3N): the wave scheme's constant pretension
    removed."""
    forces = result.signals["cable_forces"]
    offset = result.config.channel.felt_force_offset()
    if offset != 0:
        forces = np.maximum(forces - offset, 0.0)
    return forces


def master_earlier(result: TeleopRun, seconds: float) -> np.ndarray:
    """The master configuration (T, 3N) ``seconds`` before each sample (the first sample
    repeated before the run started)."""
    q_m = result.signals["master_configuration"]
    lag = int(round(seconds / (result.times[1] - result.times[0]))) if len(result.times) > 1 else 0
    return np.vstack([np.repeat(q_m[:1], lag, axis=0), q_m[: len(q_m) - lag]]) if lag else q_m


def master_one_round_trip_earlier(result: TeleopRun) -> np.ndarray:
    """The master configuration one round trip before each sample: the force felt now answers
    the command sent then."""
    return master_earlier(
        result, result.config.master_to_slave.delay + result.config.slave_to_master.delay
    )


def felt_force_lag(result: TeleopRun) -> float:
    """How long after the slave's contact [s] its force is felt: a round trip after the command
    that caused it, one way after the contact (direct and wave channels); the model-mediated
    master renders the model of the contact where the master is now, a one-way delay before the
    slave gets there (a negative lag)."""
    one_way = result.config.slave_to_master.delay
    return (
        -result.config.master_to_slave.delay if result.config.channel.renders_locally else one_way
    )


def master_when_commanded(result: TeleopRun) -> np.ndarray:
    """The master configuration that caused the force felt at each sample: one round trip earlier
    (direct and wave channels), the present one (model-mediated: rendered locally)."""
    if result.config.channel.renders_locally:
        return result.signals["master_configuration"]
    return master_one_round_trip_earlier(result)


def shifted(signal: np.ndarray, samples: int) -> np.ndarray:
    """``signal`` (T, ...) delayed by ``samples`` (> 0: the value ``samples`` earlier; < 0: later),
    padded with its first or last value."""
    if samples == 0:
        return signal
    if samples > 0:
        return np.concatenate(
            [np.repeat(signal[:1], samples, axis=0), signal[: len(signal) - samples]]
        )
    return np.concatenate([signal[-samples:], np.repeat(signal[-1:], -samples, axis=0)])


def inferred_obstacle_direction(result: TeleopRun) -> Optional[np.ndarray]:
    """(u, v) unit vector: the force-weighted mean of the master's distal bending directions,
    each force paired with the direction that caused it (``master_when_commanded``); None when
    no force was felt while the section was bent."""
    forces = felt_forces(result)
    q_then = master_when_commanded(result)
    u, v = q_then[:, 3 * DISTAL], q_then[:, 3 * DISTAL + 1]
    theta = np.hypot(u, v)
    weights = forces.sum(axis=1) * (
        theta > 0.1
    )  # every cable: the slave's whole body reports the contact
    if weights.sum() <= 0:
        return None
    unit = np.stack([u, v], axis=1) / np.maximum(theta, 1e-12)[:, None]
    inferred = (weights[:, None] * unit).sum(axis=0)
    return inferred / np.linalg.norm(inferred)


def summarize(result: TeleopRun) -> dict[str, Any]:
    """Summary figures of a run (rounded for reading; see ``diagrams/teleoperation.py``)."""
    s = result.signals
    forces = felt_forces(result)
    distal = forces[:, 3 * DISTAL : 3 * DISTAL + 3]
    summary = {
        "max_cable_force_N": float(forces.max()),
        "min_cable_force_N": float(forces.min()),
        "real_time_factor": result.real_time_factor,
        "finite": bool(all(np.all(np.isfinite(x)) for x in s.values())),
    }
    if "observed_energy" in s:
        summary["min_observed_energy_J"] = float(s["observed_energy"].min())
    experiment = result.config.experiment
    if experiment == "max_length":
        l_max = result.config.impedance.l_max[DISTAL]
        over = s["master_cable_lengths"][:, 3 * DISTAL : 3 * DISTAL + 3] - l_max
        beyond = over.max(axis=1) > 0.005
        summary["max_overextension_m"] = float(over.max())
        summary["min_force_when_5mm_beyond_N"] = (
            float(distal[beyond].min()) if np.any(beyond) else 0.0
        )
        # Proportionality: force over overextension, per cable, where beyond.
        summary["force_per_overextension_N_per_m"] = [
            float(np.median(distal[over[:, k] > 0.005, k] / over[over[:, k] > 0.005, k]))
            for k in range(3)
            if np.any(over[:, k] > 0.005)
        ]
        summary["final_distal_forces_N"] = [float(f) for f in distal[-1]]
    if experiment in ("known_obstacle", "unknown_obstacle"):
        inferred = inferred_obstacle_direction(result)
        if inferred is not None:
            cosine = inferred @ true_obstacle_direction(experiment)
            summary["obstacle_direction_error_deg"] = float(
                np.degrees(np.arccos(np.clip(cosine, -1, 1)))
            )
        if experiment == "known_obstacle":
            u = master_one_round_trip_earlier(result)[:, 3 * DISTAL]
            summary["force_while_u_nonpositive_N"] = (
                float(distal[u <= -1e-3].max()) if np.any(u <= -1e-3) else 0.0
            )
            summary["cable1_max_N"] = float(distal[:, 0].max())
            summary["cable3_max_N"] = float(distal[:, 2].max())
        elif "contact_force" in s:
            magnitude = forces.sum(axis=1)
            period = result.times[1] - result.times[0] if len(result.times) > 1 else 1.0
            # The slave's contact that the felt force reports (``felt_force_lag``).
            contact = (
                shifted(s["contact_force"][:, 0], int(round(felt_force_lag(result) / period))) > 0
            )
            impulse = magnitude.sum()
            summary["contact_force_fraction"] = (
                float(magnitude[contact].sum() / impulse) if impulse > 0 else 0.0
            )
            summary["max_contact_force_N"] = float(s["contact_force"].max())
    return summary
