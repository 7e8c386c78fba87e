"""Bilateral teleoperation of the OctArm by the HaptOct (Fig. 2.7) and experiments 1-3 (2.2.9).

``build_teleoperation_diagram(config)`` wires, as one Drake Diagram:

    Operator -> HaptOctDevice -> cable_lengths -> HaptOctImpedance -> cable_forces -> device
                                      |                      ^
                              MasterKinematics          error scaling (MatrixGain)
                                      |                      ^
                          NetworkLink (master->slave)   NetworkLink (slave->master)
                                      |                      |
                 SlaveController -> pressure saturation -> muscles -> PccPlant (OctArm)
                        ^  (error) ------------------------------------------'
                        '-- tendon_lengths (muscle lengths) <- PccPlant <-> PlanarSurface

The slave lies on a frictionless table that carries its weight (the experiments of 2.2.9),
so it is simulated without gravity. ``TeleopConfig.channel = "wave"`` replaces the two links
and the error feedback by a ``network.WaveVariableLink`` (wave variables per cable, passivity
controller on the master port); see ``continuum_drake.analysis`` for why the direct scheme
needs C_e below about 470 N/m at 0.1 s delay.

Time stepping: with a continuous slave, the 2.5 kHz haptic events would restart its
integrator every 0.4 ms. The slave is therefore a discrete PccPlant (``time_step`` 2 ms,
semi-implicit with implicit springs and dampers, stable for its fastest eigenvalue of about
-4100 1/s), like MultibodyPlant's discrete mode; the diagram then has no continuous state.
``make bench`` checks the slave's response against a continuous runge_kutta3 run
(``teleop_slave_max_error_rad``). ``slave_time_step=0`` restores the continuous plant.
"""

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, AffineSystem, ConstantVectorSource, LogVectorOutput, MatrixGain

from continuum_drake.haptoct import (
    HAPTIC_RATE,
    Bound,
    DeviceDynamics,
    HaptOctDevice,
    HaptOctImpedance,
    ImpedanceParams,
    MasterKinematics,
    Operator,
    OperatorParams,
    default_scaling,
    error_to_master_matrix,
)
from continuum_drake.network import LinkParams, NetworkLink, WaveParams, WaveVariableLink
from continuum_drake.kinematics import block_tendon_jacobian, tendon_lengths
from continuum_drake.params import HAPTOCT, OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.slave import (
    MuscleParams,
    PlanarSurface,
    SlaveController,
    SlaveControllerParams,
    SurfaceParams,
    make_muscle_actuation,
    make_pressure_saturation,
)

EXPERIMENTS = ("max_length", "known_obstacle", "unknown_obstacle")
DISTAL = 2
LOG_PERIOD = 0.01
SLAVE_TIME_STEP = 0.002
"""Default update period of the discrete slave plant [s] (5 haptic periods)."""
SWEEP_PERIOD = 8.0
"""Period of one sweep of the distal section through all directions in experiment 3 [s]."""


def master_hold():
    """Master configuration (3N) that commands the slave's rest configuration: straight, each
    section at the length the scaling maps onto the slave section's spring rest length."""
    sections = OCTARM
    G, g0 = default_scaling(sections).matrices()
    rest_command = np.concatenate([[0.0, 0.0, sec.length] for sec in sections])
    return np.linalg.solve(G, rest_command - g0)


def sweep_intent(section, theta, period, start, hold=None, ramp=1.0, alternate=False):
    """Intent rotating one master section's bending direction phi through all directions.

    The other coordinates stay at ``hold`` (default ``master_hold()``); theta [rad] is reached
    after a ``ramp`` s ease-in from ``start`` [s]; phi = 2 pi (t - start) / period, or with
    ``alternate`` back and forth (one full turn each way per period), as an operator
    exploring an unknown obstacle would, which also cancels the lag's bias in what is felt.
    """

    rest_q = master_hold() if hold is None else np.asarray(hold, dtype=float)
    zero = np.zeros_like(rest_q)

    def intent(t):
        if t <= start:
            return rest_q, zero
        q, qd = rest_q.copy(), zero.copy()
        tau = t - start
        a = min(tau / ramp, 1.0)
        da = 1.0 / ramp if tau < ramp else 0.0
        w = 2 * math.pi / period
        phi = w * tau
        if alternate and int(tau // period) % 2 == 1:
            phi, w = 2 * math.pi * (1 - (tau % period) / period), -w
        # Allen: u = -theta sin(phi), v = theta cos(phi)
        q[3 * section] = -theta * a * math.sin(phi)
        q[3 * section + 1] = theta * a * math.cos(phi)
        qd[3 * section] = -theta * (da * math.sin(phi) + a * w * math.cos(phi))
        qd[3 * section + 1] = theta * (da * math.cos(phi) - a * w * math.sin(phi))
        return q, qd

    return intent


def extension_intent(section, target, bend, start, duration, hold=None):
    """Intent extending one section from ``hold`` to ``target`` [m] with a slight v bend [rad]."""

    rest_q = master_hold() if hold is None else np.asarray(hold, dtype=float)
    zero = np.zeros_like(rest_q)
    rest_length = rest_q[3 * section + 2]

    def intent(t):
        if t <= start:
            return rest_q, zero
        q, qd = rest_q.copy(), zero.copy()
        f = min((t - start) / duration, 1.0)
        rate = 1.0 / duration if t - start < duration else 0.0
        smooth = 0.5 - 0.5 * math.cos(math.pi * f)
        dsmooth = 0.5 * math.pi * math.sin(math.pi * f) * rate
        q[3 * section + 2] = rest_length + (target - rest_length) * smooth
        qd[3 * section + 2] = (target - rest_length) * dsmooth
        q[3 * section + 1] = bend * smooth
        qd[3 * section + 1] = bend * dsmooth
        return q, qd

    return intent


@dataclass(frozen=True)
class TeleopConfig:
    """Everything that defines one teleoperation run."""

    experiment: str = "unknown_obstacle"
    duration: float = 24.0
    """Simulated time [s]."""
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    device: DeviceDynamics = field(default_factory=DeviceDynamics)
    operator: OperatorParams = field(default_factory=OperatorParams)
    master_to_slave: LinkParams = field(default_factory=LinkParams)
    slave_to_master: LinkParams = field(default_factory=lambda: LinkParams(seed=1))
    slave_controller: SlaveControllerParams = field(default_factory=SlaveControllerParams)
    muscles: MuscleParams = field(default_factory=MuscleParams)
    surface: SurfaceParams | None = None
    """The plane the slave lies against (experiment 3), or None."""
    with_slave: bool = True
    """False for the purely virtual experiments (1, 2): the slave error is then zero."""
    haptic_rate: float = HAPTIC_RATE
    quantize_encoder: bool = True
    """False: the HaptOct reads exact cable lengths (the linear analysis neglects the encoder's
    39.9 um quantization)."""
    slave_time_step: float = SLAVE_TIME_STEP
    """Update period of the discrete PccPlant slave [s]; 0 makes it continuous (then
    ``integrator`` at ``max_step`` integrates it)."""
    integrator: str = "semi_explicit_euler"
    max_step: float = 1.0 / HAPTIC_RATE
    segments_per_section: int = 2
    log_period: float = LOG_PERIOD
    """Sampling period of every logged signal [s]."""
    channel: str = "direct"
    """"direct": position forward, error-force back (2.2.6, Fig. 2.7); "wave": wave
    variables per cable with a passivity controller (``continuum_drake.network.WaveMaster``)."""
    wave: WaveParams = field(default_factory=WaveParams)
    wave_pretension: float = 3.0
    """Cable pretension of the wave scheme [N] (keeps its bilateral forces inside [0, limit])."""
    intent: object = None
    """Callable t -> (q_intent, qd_intent) for the operator."""

    def __post_init__(self):
        if self.experiment not in EXPERIMENTS + ("custom",):
            raise ValueError(f"experiment must be one of {EXPERIMENTS}, got {self.experiment!r}")
        if not (isinstance(self.duration, (int, float)) and self.duration > 0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be a positive number of seconds, got {self.duration!r}")
        if not callable(self.intent):
            raise ValueError("intent must be a callable t -> (q, qd)")
        if self.channel not in ("direct", "wave"):
            raise ValueError(f"channel must be 'direct' or 'wave', got {self.channel!r}")


def experiment_config(experiment, one_way_delay=0.0, duration=None, seed=0, **changes):
    """The TeleopConfig of one of 2.2.9's experiments (see EXPERIMENTS)."""
    if experiment not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {EXPERIMENTS}, got {experiment!r}")
    if not (isinstance(one_way_delay, (int, float)) and one_way_delay >= 0):
        raise ValueError(f"one_way_delay must be >= 0 s, got {one_way_delay!r}")
    links = dict(master_to_slave=LinkParams(delay=one_way_delay, seed=seed),
                 slave_to_master=LinkParams(delay=one_way_delay, seed=seed + 1),
                 # The watchdog allows for the nominal delay: it flags commands older than that.
                 slave_controller=SlaveControllerParams(watchdog_timeout=one_way_delay + 0.5))
    if experiment == "max_length":
        # 2.2.9.1: l_max = 13 cm on the distal cables; extend past it with a slight bend.
        config = TeleopConfig(
            experiment=experiment, duration=10.0 if duration is None else duration, with_slave=False,
            impedance=ImpedanceParams(l_max=(0.20, 0.20, 0.13), C_max=400.0),
            intent=extension_intent(DISTAL, target=0.175, bend=0.06, start=1.0, duration=6.0), **links)
    elif experiment == "known_obstacle":
        # 2.2.9.2: positive u of the distal section forbidden; sweep all directions twice.
        config = TeleopConfig(
            experiment=experiment, duration=12.0 if duration is None else duration, with_slave=False,
            impedance=ImpedanceParams(bounds=(Bound(DISTAL, "u", 0.0, +1, gain=20.0),)),
            intent=sweep_intent(DISTAL, theta=0.6, period=5.0, start=1.0), **links)
    else:
        # 2.2.9.3: the slave lies against a plane containing its straight backbone; bending
        # towards +x (v > 0) is blocked. Four sweeps of the distal section.
        config = TeleopConfig(
            experiment=experiment, duration=2.0 + 4 * SWEEP_PERIOD + 1.0 if duration is None else duration,
            surface=SurfaceParams(point=(0.0, 0.0, 0.0), normal=(-1.0, 0.0, 0.0)),
            impedance=ImpedanceParams(error_deadband=3e-4),
            intent=sweep_intent(DISTAL, theta=0.6, period=SWEEP_PERIOD, start=2.0, alternate=True), **links)
    return replace(config, **changes) if changes else config


def slave_model(config):
    """The extensible 3-section OctArm, gravity-free (on its table)."""
    return PccModel(OCTARM, config.segments_per_section, extensible=True, gravity=(0.0, 0.0, 0.0))


def build_teleoperation_diagram(config, with_loggers=True):
    """Build the Fig. 2.7 loop. Returns (diagram, handles): handles maps names to subsystems
    (device, operator, impedance, master_kinematics, link_m2s, link_s2m, controller, plant,
    surface) and, with ``with_loggers``, "log_*" VectorLogSinks (every ``config.log_period``)."""
    builder = DiagramBuilder()

    def log(port):
        return LogVectorOutput(port, builder, config.log_period) if with_loggers else None

    h = {}
    N = HAPTOCT.num_sections
    model = slave_model(config)
    scaling = default_scaling(model.sections)
    h["device"] = device = builder.AddNamedSystem(
        "haptoct_device", HaptOctDevice(dynamics=config.device, rate=config.haptic_rate,
                                        initial=config.intent(0.0)[0], quantize_encoder=config.quantize_encoder))
    intent = config.intent
    if config.channel == "wave":
        # The hand also balances the wave scheme's constant cable pretension (3 cables each).
        offset = np.tile([0.0, 0.0, 3 * config.wave_pretension / config.operator.axial_stiffness], N)

        def intent(t, base=config.intent):
            q, qd = base(t)
            return q + offset, qd
    h["operator"] = operator = builder.AddNamedSystem("operator", Operator(intent, N, config.operator))
    h["impedance"] = impedance = builder.AddNamedSystem(
        "impedance", HaptOctImpedance(config.impedance, rate=config.haptic_rate))
    builder.Connect(device.GetOutputPort("configuration"), operator.GetInputPort("device_configuration"))
    builder.Connect(device.GetOutputPort("velocity"), operator.GetInputPort("device_velocity"))
    builder.Connect(operator.GetOutputPort("force"), device.GetInputPort("operator_force"))
    builder.Connect(device.GetOutputPort("cable_lengths"), impedance.GetInputPort("cable_lengths"))
    h["master_kinematics"] = master = builder.AddNamedSystem("master_kinematics", MasterKinematics(scaling))
    builder.Connect(device.GetOutputPort("cable_lengths"), master.GetInputPort("cable_lengths"))
    rest_command = np.concatenate([[0.0, 0.0, s.length] for s in model.sections])
    E = error_to_master_matrix(scaling, model.sections)
    if config.channel == "direct":
        h["link_m2s"] = link_m2s = builder.AddNamedSystem(
            "link_master_to_slave", NetworkLink(3 * N, config.master_to_slave, initial=rest_command))
        builder.Connect(master.GetOutputPort("command"), link_m2s.GetInputPort("input"))
        h["link_s2m"] = link_s2m = builder.AddNamedSystem(
            "link_slave_to_master", NetworkLink(3 * N, config.slave_to_master))
        h["error_scaling"] = to_master = builder.AddNamedSystem("error_to_master", MatrixGain(E))
        builder.Connect(link_s2m.GetOutputPort("output"), to_master.get_input_port(0))
        builder.Connect(to_master.get_output_port(0), impedance.GetInputPort("slave_error"))
        command_port, error_sink = link_m2s.GetOutputPort("output"), link_s2m.GetInputPort("input")
        age_port = link_m2s.GetOutputPort("age")
        error_log = to_master.get_output_port(0)
    else:
        master_lengths = device.cable_lengths(config.intent(0.0)[0])
        h["wave_link"] = wave = builder.AddNamedSystem("wave_variable_link", WaveVariableLink(
            3 * N, config.wave, config.master_to_slave, config.slave_to_master, master_lengths,
            config.haptic_rate, config.wave_pretension, config.impedance.force_limit, config.impedance.C_e))
        velocity = builder.AddNamedSystem("cable_velocity", MatrixGain(device._J_block))
        builder.Connect(device.GetOutputPort("velocity"), velocity.get_input_port(0))
        builder.Connect(velocity.get_output_port(0), wave.GetInputPort("master_velocity"))
        builder.Connect(device.GetOutputPort("cable_lengths"), wave.GetInputPort("master_position"))
        # The slave follows the wave command (cable lengths in master units) through the
        # same kinematics and scaling as the direct scheme (affine: Table 2.1 is linear).
        G, g0 = scaling.matrices()
        K = G @ np.linalg.inv(device._J_block)
        to_command = builder.AddNamedSystem("wave_command", AffineSystem(
            np.zeros((0, 0)), np.zeros((0, 3 * N)), np.zeros(0), np.zeros((3 * N, 0)), K, g0))
        builder.Connect(wave.GetOutputPort("command"), to_command.get_input_port(0))
        # The slave's cable lengths in master units: x_s = J_m G^-1 (J_s^-1 l_s - g0), affine.
        J_s = block_tendon_jacobian([sec.d for sec in model.sections])
        back = device._J_block @ np.linalg.inv(G)
        to_master_units = builder.AddNamedSystem("slave_position", AffineSystem(
            np.zeros((0, 0)), np.zeros((0, 3 * N)), np.zeros(0), np.zeros((3 * N, 0)),
            back @ np.linalg.inv(J_s), -back @ g0))
        builder.Connect(to_master_units.get_output_port(0), wave.GetInputPort("slave_position"))
        # Local display terms (max length, virtual bounds) still come from the impedance.
        no_error = builder.AddNamedSystem("no_error", ConstantVectorSource(np.zeros(3 * N)))
        builder.Connect(no_error.get_output_port(0), impedance.GetInputPort("slave_error"))
        total = builder.AddNamedSystem("cable_force_sum", Adder(2, 3 * N))
        command_port, error_sink = to_command.get_output_port(0), None
        age_port = wave.GetOutputPort("command_age")
        error_log = wave.GetOutputPort("master_force")
        h["log_energy"] = log(wave.GetOutputPort("observed_energy"))
    if config.channel == "direct":
        builder.Connect(impedance.GetOutputPort("cable_forces"), device.GetInputPort("cable_forces"))
        force_port = impedance.GetOutputPort("cable_forces")
    else:
        builder.Connect(impedance.GetOutputPort("cable_forces"), total.get_input_port(0))
        builder.Connect(wave.GetOutputPort("master_force"), total.get_input_port(1))
        builder.Connect(total.get_output_port(0), device.GetInputPort("cable_forces"))
        force_port = total.get_output_port(0)
    h["model"] = model
    if config.with_slave:
        h["plant"] = plant = builder.AddNamedSystem("octarm", PccPlant(model, time_step=config.slave_time_step))
        h["controller"] = controller = builder.AddNamedSystem(
            "slave_controller", SlaveController(model, config.muscles, config.slave_controller))
        saturation = builder.AddNamedSystem("pressure_saturation", make_pressure_saturation(model, config.muscles))
        muscles = builder.AddNamedSystem("muscles", make_muscle_actuation(model, config.muscles))
        builder.Connect(command_port, controller.GetInputPort("command"))
        builder.Connect(age_port, controller.GetInputPort("command_age"))
        builder.Connect(plant.GetOutputPort("tendon_lengths"), controller.GetInputPort("muscle_lengths"))
        builder.Connect(controller.GetOutputPort("pressures"), saturation.get_input_port(0))
        builder.Connect(saturation.get_output_port(0), muscles.get_input_port(0))
        builder.Connect(muscles.get_output_port(0), plant.GetInputPort("tau"))
        if error_sink is not None:
            builder.Connect(controller.GetOutputPort("error"), error_sink)
        else:
            builder.Connect(plant.GetOutputPort("tendon_lengths"), to_master_units.get_input_port(0))
        if config.surface is not None:
            h["surface"] = surface = builder.AddNamedSystem("surface", PlanarSurface(model, config.surface))
            builder.Connect(plant.GetOutputPort("state"), surface.GetInputPort("state"))
            builder.Connect(surface.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces"))
            h["log_contact"] = log(surface.GetOutputPort("contact_force"))
        h["log_slave"] = log(plant.GetOutputPort("section_bends"))
        h["log_slave_state"] = log(plant.GetOutputPort("state"))
        h["log_pressures"] = log(saturation.get_output_port(0))
        h["log_watchdog"] = log(controller.GetOutputPort("watchdog"))
    else:
        if error_sink is not None:
            zero = builder.AddNamedSystem("no_slave", ConstantVectorSource(np.zeros(3 * N)))
            builder.Connect(zero.get_output_port(0), error_sink)
        else:
            still = builder.AddNamedSystem("no_slave", ConstantVectorSource(
                np.concatenate([tendon_lengths(0.0, 0.0, sec.length, sec.d) for sec in model.sections])))
            builder.Connect(still.get_output_port(0), to_master_units.get_input_port(0))
    h["log_master"] = log(device.GetOutputPort("configuration"))
    h["log_lengths"] = log(device.GetOutputPort("cable_lengths"))
    h["log_forces"] = log(force_port)
    h["log_hand"] = log(operator.GetOutputPort("force"))
    h["log_command"] = log(command_port)
    h["log_error"] = log(error_log)
    diagram = builder.Build()
    diagram.set_name("teleoperation")
    return diagram, {k: v for k, v in h.items() if v is not None}


@dataclass
class TeleopResult:
    """Logged signals (time rows) and summary numbers of one run."""

    config: TeleopConfig
    times: np.ndarray
    signals: dict
    summary: dict
    wall_time: float
    model: PccModel

    @property
    def real_time_factor(self):
        return self.config.duration / self.wall_time


def simulate_teleoperation(config, diagram=None, handles=None, progress=None):
    """Run a config; returns TeleopResult. ``progress(t)`` is called every simulated second."""
    if diagram is None:
        diagram, handles = build_teleoperation_diagram(config)
    simulator = Simulator(diagram)
    if config.slave_time_step == 0:
        integrator = ResetIntegratorFromFlags(simulator, config.integrator, config.max_step)
        if config.integrator not in ("semi_explicit_euler", "explicit_euler", "runge_kutta2"):
            integrator.set_fixed_step_mode(True)  # error-controlled schemes: fixed max_step
    simulator.Initialize()
    start = time.perf_counter()
    t = 0.0
    while t < config.duration:
        t = min(config.duration, t + 1.0)
        simulator.AdvanceTo(t)
        if progress is not None:
            progress(t)
    wall = time.perf_counter() - start
    context = simulator.get_context()
    signals = {}
    times = None
    for name, logger in handles.items():
        if name.startswith("log_"):
            log = logger.FindLog(context)
            times = log.sample_times() if times is None else times
            signals[name[4:]] = log.data().T
    result = TeleopResult(config, times, signals, {}, wall, handles["model"])
    result.summary = summarize(result)
    return result


def run_teleoperation(experiment, one_way_delay=0.0, duration=None, seed=0, progress=None, **changes):
    """Run one of EXPERIMENTS; returns a TeleopResult with ``summary``."""
    return simulate_teleoperation(experiment_config(experiment, one_way_delay, duration, seed, **changes),
                                  progress=progress)


def bending_direction(u, v):
    """Allen bending direction phi = atan2(-u, v) [rad] (Table 2.1)."""
    return np.arctan2(-u, v)


def summarize(result):
    """Summary figures of a run (see ``diagrams/teleoperation.py``)."""
    s = result.signals
    forces = s["forces"]
    if result.config.channel == "wave":  # what the operator feels beyond the constant pretension
        forces = np.maximum(forces - result.config.wave_pretension, 0.0)
    distal = forces[:, 3 * DISTAL: 3 * DISTAL + 3]
    summary = {"max_cable_force_N": float(forces.max()), "min_cable_force_N": float(forces.min()),
               "real_time_factor": result.config.duration / result.wall_time,
               "finite": bool(all(np.all(np.isfinite(x)) for x in s.values()))}
    if "energy" in s:
        summary["min_observed_energy_J"] = float(s["energy"].min())
    q_m = s["master"]
    if result.config.experiment == "max_length":
        l_max = result.config.impedance.l_max[DISTAL]
        lengths = s["lengths"][:, 3 * DISTAL: 3 * DISTAL + 3]
        over = lengths - l_max
        beyond = over.max(axis=1) > 0.005
        summary["max_overextension_m"] = float(over.max())
        summary["min_force_when_5mm_beyond_N"] = float(distal[beyond].min()) if np.any(beyond) else 0.0
        # Proportionality: force over overextension, per cable, where beyond.
        ratios = [float(np.median(distal[over[:, k] > 0.005, k] / over[over[:, k] > 0.005, k]))
                  for k in range(3) if np.any(over[:, k] > 0.005)]
        summary["force_per_overextension_N_per_m"] = ratios
        summary["final_distal_forces_N"] = [float(f) for f in distal[-1]]
    if result.config.experiment in ("known_obstacle", "unknown_obstacle"):
        # The force felt now answers the command sent one round trip ago: pair each force
        # sample with the master's bending direction of that time.
        round_trip = result.config.master_to_slave.delay + result.config.slave_to_master.delay
        lag = int(round(round_trip / (result.times[1] - result.times[0]))) if len(result.times) > 1 else 0
        q_then = np.vstack([np.repeat(q_m[:1], lag, axis=0), q_m[: len(q_m) - lag]]) if lag else q_m
        u, v = q_then[:, 3 * DISTAL], q_then[:, 3 * DISTAL + 1]
        magnitude = forces.sum(axis=1)  # every cable: the slave's whole body reports the contact
        theta = np.hypot(u, v)
        moving = theta > 0.1
        weights = magnitude * moving
        unit = np.stack([u, v], axis=1) / np.maximum(theta, 1e-12)[:, None]
        if weights.sum() > 0:
            inferred = (weights[:, None] * unit).sum(axis=0)
            true_normal = np.array([1.0, 0.0]) if result.config.experiment == "known_obstacle" else np.array([0.0, 1.0])
            cosine = inferred @ true_normal / np.linalg.norm(inferred)
            summary["obstacle_direction_error_deg"] = float(np.degrees(np.arccos(np.clip(cosine, -1, 1))))
        if result.config.experiment == "known_obstacle":
            summary["force_while_u_nonpositive_N"] = float(distal[u <= -1e-3].max()) if np.any(u <= -1e-3) else 0.0
            summary["cable1_max_N"] = float(distal[:, 0].max())
            summary["cable3_max_N"] = float(distal[:, 2].max())
        elif "contact" in s:
            contact = s["contact"][:, 0] > 0
            impulse = magnitude.sum()
            summary["contact_force_fraction"] = float(magnitude[contact].sum() / impulse) if impulse > 0 else 0.0
            summary["max_contact_force_N"] = float(s["contact"].max())
    return summary
