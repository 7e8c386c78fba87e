"""Configuration of one teleoperation loop (Fig. 2.7): ``TeleopConfig`` and the operator intents.

Every field is YAML-loadable with ``continuum_drake.config_io.load_config`` (Drake's
``yaml_load_typed``), so a run is repeatable from its file alone.
"""

import math
from dataclasses import dataclass, field
from typing import Optional, Union, get_args

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from continuum_drake.contact import ContactScene
from continuum_drake.data.recorder import RecordingConfig
from continuum_drake.haptoct import DeviceDynamics, ImpedanceParams, OperatorParams, default_scaling
from continuum_drake.network import LinkParams
from continuum_drake.params import HAPTIC_RATE, HAPTOCT, NO_GRAVITY, OCTARM
from continuum_drake.robot import RobotConfig
from continuum_drake.sensing import SENSING, EstimationConfig
from continuum_drake.slave import MuscleParams, SlaveControllerParams, SurfaceParams
from continuum_drake.teleop.channels import ChannelConfig, DirectChannelConfig
from continuum_drake.tendons import TendonDrive
from continuum_drake.validation import (
    require,
    require_choice,
    require_fields,
    require_instance,
    require_int,
    require_nonnegative,
    require_positive,
    require_rate,
    require_time,
    require_vector,
)

SLAVE_TIME_STEP = 0.002
"""Default update period of the discrete slave plant [s] (5 haptic periods)."""

LOG_PERIOD = 0.01
"""Default sampling period of logged signals [s]."""


def master_hold() -> np.ndarray:
    """Master configuration (3N: u, v [rad], s [m] per section) that commands the slave's rest
    configuration: straight, each section at the length the scaling maps onto the slave
    section's spring rest length."""
    G, g0 = default_scaling(OCTARM).matrices()
    rest_command = np.concatenate([[0.0, 0.0, sec.length] for sec in OCTARM])
    return np.linalg.solve(G, rest_command - g0)


def _hold(configuration, name):
    if configuration is None:
        return master_hold()
    require_vector(f"{name}.configuration", configuration, 3 * HAPTOCT.num_sections)
    return np.asarray(configuration, dtype=float)


@dataclass
class HoldIntent:
    """The operator holds the master at ``configuration`` (3N; default ``master_hold()``)."""

    configuration: Optional[list[float]] = None

    def __post_init__(self):
        self._q = _hold(self.configuration, "HoldIntent")
        self._zero = np.zeros_like(self._q)

    def __call__(self, t):
        """(q_intent, qd_intent) at time t [s]."""
        return self._q, self._zero


@dataclass
class SweepIntent:
    """The operator rotates one master section's bending direction phi through all directions.

    The other coordinates stay at ``hold`` (default ``master_hold()``); the bend ``theta``
    [rad] is reached after a ``ramp`` [s] ease-in from ``start`` [s]; phi = 2 pi (t - start) /
    ``period``, or with ``alternate`` back and forth (one full turn each way per period).
    Allen coordinates: u = -theta sin(phi), v = theta cos(phi).
    """

    section: int = 2
    theta: float = 0.6
    period: float = 8.0
    start: float = 2.0
    ramp: float = 1.0
    alternate: bool = False
    hold: Optional[list[float]] = None

    def __post_init__(self):
        require_fields(self)
        require_int("SweepIntent.section", self.section, 0)
        require("SweepIntent.theta", self.theta)
        require_positive("SweepIntent.period", self.period)
        require_nonnegative("SweepIntent.start", self.start)
        require_positive("SweepIntent.ramp", self.ramp)
        self._rest = _hold(self.hold, "SweepIntent")
        if 3 * self.section + 2 >= self._rest.size:
            raise ValueError(
                f"SweepIntent.section must be < {self._rest.size // 3}, got {self.section}"
            )
        self._zero = np.zeros_like(self._rest)

    def __call__(self, t):
        if t <= self.start:
            return self._rest, self._zero
        q, qd = self._rest.copy(), self._zero.copy()
        tau = t - self.start
        a = min(tau / self.ramp, 1.0)
        da = 1.0 / self.ramp if tau < self.ramp else 0.0
        w = 2 * math.pi / self.period
        phi = w * tau
        if self.alternate and int(tau // self.period) % 2 == 1:
            phi, w = 2 * math.pi * (1 - (tau % self.period) / self.period), -w
        i, theta = 3 * self.section, self.theta
        q[i] = -theta * a * math.sin(phi)
        q[i + 1] = theta * a * math.cos(phi)
        qd[i] = -theta * (da * math.sin(phi) + a * w * math.cos(phi))
        qd[i + 1] = theta * (da * math.cos(phi) - a * w * math.sin(phi))
        return q, qd


@dataclass
class ExtensionIntent:
    """The operator extends one section from ``hold`` to length ``target`` [m] with a slight v
    ``bend`` [rad], smoothly (half a cosine) from ``start`` [s] over ``duration`` [s]."""

    section: int = 2
    target: float = 0.175
    bend: float = 0.06
    start: float = 1.0
    duration: float = 6.0
    hold: Optional[list[float]] = None

    def __post_init__(self):
        require_fields(self)
        require_int("ExtensionIntent.section", self.section, 0)
        require_positive("ExtensionIntent.target", self.target)
        require("ExtensionIntent.bend", self.bend)
        require_nonnegative("ExtensionIntent.start", self.start)
        require_positive("ExtensionIntent.duration", self.duration)
        self._rest = _hold(self.hold, "ExtensionIntent")
        if 3 * self.section + 2 >= self._rest.size:
            raise ValueError(
                f"ExtensionIntent.section must be < {self._rest.size // 3}, got {self.section}"
            )
        self._zero = np.zeros_like(self._rest)

    def __call__(self, t):
        if t <= self.start:
            return self._rest, self._zero
        q, qd = self._rest.copy(), self._zero.copy()
        i = 3 * self.section
        f = min((t - self.start) / self.duration, 1.0)
        rate = 1.0 / self.duration if t - self.start < self.duration else 0.0
        smooth = 0.5 - 0.5 * math.cos(math.pi * f)
        dsmooth = 0.5 * math.pi * math.sin(math.pi * f) * rate
        rest_length = self._rest[i + 2]
        q[i + 2] = rest_length + (self.target - rest_length) * smooth
        qd[i + 2] = (self.target - rest_length) * dsmooth
        q[i + 1] = self.bend * smooth
        qd[i + 1] = self.bend * dsmooth
        return q, qd


Intent = Union[HoldIntent, SweepIntent, ExtensionIntent]
"""The operator intents a YAML file can name (``!SweepIntent`` ...). In Python, any callable
t -> (q_intent, qd_intent) works."""


SLAVES = ("octarm", "tendril")
"""The kinds of slave a loop can drive: the pneumatic OctArm, the tendon-driven Tendril."""


def default_simulator_config() -> SimulatorConfig:
    """Fixed-step semi-explicit Euler at the haptic period: used only when the slave is
    continuous (``slave_time_step = 0``); the default loop is all discrete."""
    return SimulatorConfig(
        integration_scheme="semi_explicit_euler",
        max_step_size=1.0 / HAPTIC_RATE,
        use_error_control=False,
    )


@dataclass
class TeleopConfig:
    """Everything that defines one teleoperation loop (Fig. 2.7) and its run."""

    experiment: str = "custom"
    """A label for the run (the experiments use 2.2.9's names)."""
    duration: float = 24.0
    """Simulated time [s]."""
    intent: Intent = field(default_factory=HoldIntent)
    """What the operator's hand does: t -> (q_intent, qd_intent) (3N each)."""
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    device: DeviceDynamics = field(default_factory=DeviceDynamics)
    operator: OperatorParams = field(default_factory=OperatorParams)
    master_to_slave: LinkParams = field(default_factory=LinkParams)
    slave_to_master: LinkParams = field(default_factory=lambda: LinkParams(seed=1))
    slave_controller: SlaveControllerParams = field(default_factory=SlaveControllerParams)
    muscles: MuscleParams = field(default_factory=MuscleParams)
    surface: Optional[SurfaceParams] = None
    """The plane the slave lies against (experiment 3), or None."""
    extra_surfaces: list[SurfaceParams] = field(default_factory=list)
    """More planes beside ``surface`` (e.g. one that appears during the run); their contact
    forces add to its."""
    body_contact: Optional[ContactScene] = None
    """Obstacles the slave's whole body touches (``contact.BodyContact``: a capsule per link,
    any Drake shape; ``contact.surface_scene`` gives a plane as a box), or None. Its forces
    add to the surfaces'."""
    with_slave: bool = True
    """False for the purely virtual experiments (1, 2): the slave error is then zero."""
    haptic_rate: float = HAPTIC_RATE
    """Rate of the device and impedance loop [Hz]."""
    quantize_encoder: bool = True
    """False: the HaptOct reads exact cable lengths (the linear analysis neglects the encoder's
    39.9 um quantization)."""
    slave_time_step: float = SLAVE_TIME_STEP
    """Update period of the discrete PccPlant slave [s]; 0 makes it continuous (then
    ``simulator_config`` integrates it)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The slave robot: its preset, sections, segments per section and joint placement (its
    ``PccModel`` is built once, by ``AddOctArmSlave``)."""
    slave: str = "octarm"
    """Which kind of robot the slave is (``SLAVES``): "octarm", pneumatic (``AddOctArmSlave``;
    ``robot`` extensible), or "tendril", tendon-driven (``AddTendrilTeleopSlave``; ``robot`` an
    inextensible one such as the "tendril3" preset, driven as ``tendons`` says; direct channel
    and ground-truth sensing only)."""
    tendons: TendonDrive = field(default_factory=TendonDrive)
    """The tendons of a "tendril" slave: routing, control mode and controller gains."""
    slave_gravity: list[float] = field(default_factory=lambda: list(NO_GRAVITY))
    """Gravitational acceleration in the slave's base frame [m/s^2]: none for the arm on its
    table (2.2.9), ``[0, 0, 9.81]`` for it hanging as in the KMF experiments (4.2.5)."""
    log_period: float = LOG_PERIOD
    """Sampling period of the signals the experiments log [s]."""
    channel: ChannelConfig = field(default_factory=DirectChannelConfig)
    """The channel between master and slave and its parameters (``teleop.channels``), tagged in
    YAML: ``channel: !WaveChannelConfig {pretension: 3.0}``; the direct channel is the default."""
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)
    """Drake's integrator settings (applied with ``ApplySimulatorConfig``)."""
    sensing: str = "ground_truth"
    """What the slave's loops read (``sensing.SENSING``): ``ground_truth`` (the plant's muscle
    lengths, bends and contact forces) or ``estimated`` (its sensors, the state estimator and
    the contact estimator of ``estimation``; no loop then reads a simulated contact force)."""
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    """The sensors and estimators ``sensing: estimated`` runs."""
    recording: Optional[RecordingConfig] = None
    """A rosbag2 recording of the run (``data.RecordingConfig``; docs/data.md), or none."""

    def __post_init__(self):
        require_fields(self, skip=("intent", "channel"))
        if not isinstance(self.experiment, str):
            raise ValueError(f"experiment must be a str label, got {self.experiment!r}")
        require_time("duration", self.duration)
        if not callable(self.intent):
            raise ValueError("intent must be a callable t -> (q, qd) (e.g. a SweepIntent)")
        for name, cls in (
            ("impedance", ImpedanceParams),
            ("device", DeviceDynamics),
            ("operator", OperatorParams),
            ("master_to_slave", LinkParams),
            ("slave_to_master", LinkParams),
            ("slave_controller", SlaveControllerParams),
            ("muscles", MuscleParams),
            ("simulator_config", SimulatorConfig),
            ("robot", RobotConfig),
            ("estimation", EstimationConfig),
        ):
            require_instance(name, getattr(self, name), cls)
        if self.surface is not None:
            require_instance("surface", self.surface, SurfaceParams)
        if self.body_contact is not None:
            require_instance("body_contact", self.body_contact, ContactScene)
            self.body_contact.require_fixed("body_contact")
        if self.recording is not None:
            require_instance("recording", self.recording, RecordingConfig)
        if not isinstance(self.extra_surfaces, (list, tuple)):
            raise ValueError(
                f"extra_surfaces must be a list of SurfaceParams, got {self.extra_surfaces!r:.100}"
            )
        for k, extra in enumerate(self.extra_surfaces):
            require_instance(f"extra_surfaces[{k}]", extra, SurfaceParams)
        if len(self.extra_surfaces) > 0 and self.surface is None:
            raise ValueError("extra_surfaces needs a surface")
        require_choice("sensing", self.sensing, SENSING)
        require_rate("haptic_rate", self.haptic_rate)
        require_time("slave_time_step", self.slave_time_step, zero=True)
        require_choice("slave", self.slave, SLAVES)
        require_instance("tendons", self.tendons, TendonDrive)
        require_vector("slave_gravity", self.slave_gravity, 3)
        if self.slave == "octarm":
            self.robot.require_extensible("robot")
        else:
            self._check_tendril_slave()
        if len(self.robot.sections()) != HAPTOCT.num_sections:
            raise ValueError(
                f"robot.num_sections must equal the HaptOct's {HAPTOCT.num_sections} sections (the "
                f"master maps section to section), got {len(self.robot.sections())}"
            )
        require_time("log_period", self.log_period)
        if not isinstance(self.channel, get_args(ChannelConfig)):
            raise ValueError(
                f"channel must be one of {', '.join(c.__name__ for c in get_args(ChannelConfig))}, "
                f"got {self.channel!r:.100}"
            )
        # The slave's watchdog reads the command link, the master program's feedback watchdog
        # the feedback link: the margin must suit both.
        for link in (self.master_to_slave, self.slave_to_master):
            link.check_watchdog_margin(self.slave_controller.watchdog_margin, "slave_controller")
        require_choice(
            "simulator_config.integration_scheme",
            self.simulator_config.integration_scheme,
            GetIntegrationSchemes(),
        )
        if self.slave_time_step == 0:
            require_positive("simulator_config.max_step_size", self.simulator_config.max_step_size)

    def _check_tendril_slave(self) -> None:
        for i, section in enumerate(self.robot.sections()):
            if section.extensible:
                raise ValueError(
                    f"robot: section {i} is extensible: slave 'tendril' needs an inextensible "
                    f"robot (e.g. robot.preset 'tendril3')"
                )
        if not isinstance(self.channel, DirectChannelConfig):
            raise ValueError(
                f"channel: slave 'tendril' runs over the direct channel only, got "
                f"{type(self.channel).__name__}"
            )
        if self.sensing != "ground_truth":
            raise ValueError(
                "sensing: slave 'tendril' reads its tendons' load cells and encoders; the "
                "'estimated' sensing is the OctArm's"
            )
        gains = self.slave_controller
        if gains.law != "pd" or gains.feedforward != "none":
            raise ValueError(
                f"slave_controller: law {gains.law!r} and feedforward {gains.feedforward!r} are "
                "the OctArm's; slave 'tendril' takes its own in tendons.law and "
                "tendons.feedforward"
            )

    def slave_watchdog_timeout(self) -> float:
        """The command age [s] beyond which the slave holds its last good command: the
        ``master_to_slave`` link's delay plus jitter plus ``slave_controller.watchdog_margin``."""
        return self.master_to_slave.watchdog_timeout(self.slave_controller.watchdog_margin)
