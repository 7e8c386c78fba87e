"""Stability of model-mediated teleoperation (``network.model_mediated``) held against a
contact, as a periodic linear system (``analysis.LinearTeleoperation``).

At a contact the rendered wall holds the master and the slave is blocked by the obstacle. Two
loops remain:

* the local one at the haptic rate h: the HaptOct's semi-implicit Euler step (its own
  coefficients), the operator's hand (a spring and damper to the held intent) and the
  renderer's wall, F = g p pulls / d on the section's cables with p = n . (u, v) - c;
* the slow one through both links: the master's bend along n goes to the slave with the
  forward link (sampled every L ticks, delivered d ticks later); the slave's reached bend r
  along n follows (1 - kappa) times its command with the time constant tau (a first-order lag,
  exact over each tick), and it reports its command minus r (at rest kappa times the command;
  kappa = 1: blocked); that error comes back over the other link, and the drift correction
  moves the wall, c = c_model + depth - g_d (lag - tolerance).

The model itself is constant under small perturbations: its boundary comes from contact
onsets and its stiffness only scales the display. Each link is a shift register of the packets
in flight, as in ``analysis``. The state is [q (9), qd (9), F (3), c, forward packets,
forward held, r, back packets, back held]; the per-tick maps repeat every L ticks, and the loop
is stable when the spectral radius of their product is below 1. ``measure_contact_point`` takes
kappa and tau from the nonlinear slave.
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np

from continuum_drake.analysis.direct import LinearTeleoperation
from continuum_drake.haptoct import HaptOctDevice
from continuum_drake.kinematics import tendon_jacobian
from continuum_drake.network.model_mediated import ModelRenderer
from continuum_drake.params import HAPTOCT
from continuum_drake.teleop import ModelMediatedChannelConfig, TeleopConfig
from continuum_drake.validation import (
    require,
    require_instance,
    require_nonnegative,
    require_positive,
)


@dataclass(frozen=True)
class ContactPoint:
    """The operating point of ``linearize_model_mediated``."""

    normal: tuple = (0.0, 1.0)
    """The model's unit normal (n_u, n_v) in the section's bends (experiment 3: +v)."""
    kappa: float = 1.0
    """The slave's command-minus-reached bend per unit of command along the normal, at rest
    (1: blocked)."""
    slave_time_constant: float = 0.0
    """tau [s]: the slave's reached bend follows its command as a first-order lag (0: at once)."""
    engaged: bool = True
    """Whether the drift correction acts (the slave short of its command beyond the tolerance,
    the wall holding the master below 90% of the force limit)."""

    def __post_init__(self):
        require("kappa", self.kappa, lambda x: 0 <= x <= 1, "a fraction in [0, 1]")
        require_nonnegative("slave_time_constant", self.slave_time_constant)
        if len(self.normal) != 2 or not math.isclose(math.hypot(*self.normal), 1.0, rel_tol=1e-9):
            raise ValueError(f"normal must be a unit 2-vector (n_u, n_v), got {self.normal}")


def _ticks(seconds, h, name):
    ticks = seconds / h
    if abs(ticks - round(ticks)) > 1e-6:
        raise ValueError(f"{name} ({seconds} s) must be a whole number of haptic periods ({h} s)")
    return int(round(ticks))


def linearize_model_mediated(
    config: TeleopConfig, point: ContactPoint = ContactPoint(), drift_gain: Optional[float] = None
) -> LinearTeleoperation:
    """The model-mediated loop of ``config`` (a ``TeleopConfig``; its links' delay and rate,
    both directions equal, whole haptic periods) at ``point`` as a ``LinearTeleoperation``
    with period L = link period / h. ``drift_gain`` overrides
    ``config.channel.model_renderer``'s."""
    require_instance("config", config, TeleopConfig)
    require_instance("config.channel", config.channel, ModelMediatedChannelConfig)
    require_instance("point", point, ContactPoint)
    forward, back = config.master_to_slave, config.slave_to_master
    if (forward.delay, forward.rate) != (back.delay, back.rate):
        raise ValueError("linearize_model_mediated needs the same delay and rate both ways")
    g_d = config.channel.model_renderer.drift_gain if drift_gain is None else drift_gain
    require_nonnegative("drift_gain", g_d)
    h = 1.0 / config.haptic_rate
    L = _ticks(1.0 / forward.rate, h, "the link period")
    d = _ticks(forward.delay, h, "the delay")
    require_positive("link period in ticks", L)

    device = HaptOctDevice(dynamics=config.device, rate=config.haptic_rate, quantize_encoder=False)
    keep, gain = device.step_coefficients()
    n9 = 3 * device.N
    K = np.tile(
        [
            config.operator.bend_stiffness,
            config.operator.bend_stiffness,
            config.operator.axial_stiffness,
        ],
        device.N,
    )
    B = np.tile(
        [config.operator.bend_damping, config.operator.bend_damping, config.operator.axial_damping],
        device.N,
    )
    renderer = ModelRenderer(
        config.channel.model_renderer, rate=config.haptic_rate, dynamics=config.device
    )
    section = config.channel.model_renderer.section
    nu, nv = point.normal
    J = tendon_jacobian(HAPTOCT.cable_offset)
    pulls = np.maximum(J[:, 0] * nu + J[:, 1] * nv, 0.0) / HAPTOCT.cable_offset
    wall = renderer.gain * pulls  # F = wall * p on the section's 3 cables [N per rad]
    cables = slice(3 * section, 3 * section + 3)
    u_index, v_index = 3 * section, 3 * section + 1

    slot = d // L  # position of the arriving packet in its register (0: sent this tick)
    m = slot + 1
    names = [
        "dev_q",
        "dev_qd",
        "ren_F",
        "ren_c",
        "fwd_packets",
        "fwd_held",
        "slave_r",
        "back_packets",
        "back_held",
    ]
    sizes = [n9, n9, 3, 1, m, 1, 1, m, 1]
    starts = np.cumsum([0] + sizes)
    blocks = {name: slice(int(a), int(b)) for name, a, b in zip(names, starts[:-1], starts[1:])}
    size = int(starts[-1])
    iq, iqd, iF, ic = blocks["dev_q"], blocks["dev_qd"], blocks["ren_F"], blocks["ren_c"].start
    fwd, fwd_held = blocks["fwd_packets"], blocks["fwd_held"].start
    bck, bck_held = blocks["back_packets"], blocks["back_held"].start
    ir = blocks["slave_r"].start
    tau = point.slave_time_constant
    fade = math.exp(-h / tau) if tau > 0 else 0.0
    # The slave over one tick: r+ = fade r + (1 - fade)(1 - kappa) command; it reports
    # command - r+.
    Ar = np.zeros(size)
    Ar[ir], Ar[fwd_held] = fade, (1.0 - fade) * (1.0 - point.kappa)
    report = -Ar
    report[fwd_held] += 1.0

    # Device: qd+ = keep qd + gain (-K q - B qd - J^T F), q+ = q + h qd+.
    JT = device.cable_jacobian.T[:, cables]  # coordinates <- the section's cable forces
    Aqd = np.zeros((n9, size))
    Aqd[:, iq] = np.diag(-gain * K)
    Aqd[:, iqd] = np.diag(keep - gain * B)
    Aqd[:, iF] = -gain[:, None] * JT
    Aq = h * Aqd
    Aq[:, iq] += np.eye(n9)
    AF = np.zeros((3, size))
    AF[:, u_index], AF[:, v_index], AF[:, ic] = wall * nu, wall * nv, -wall
    Ac = np.zeros(size)
    if point.engaged:
        Ac[bck_held] = -g_d

    maps = []
    for k in range(L):
        A = np.zeros((size, size))
        A[iq], A[iqd], A[iF], A[ic], A[ir] = Aq, Aqd, AF, Ac, Ar
        send, arrive = k % L == 0, (k - d) % L == 0
        for packets, held, signal in ((fwd, fwd_held, "master"), (bck, bck_held, "slave")):
            rows = np.arange(packets.start, packets.stop)
            if send:  # shift, and put this tick's sample in front
                A[rows[1:], rows[:-1]] = 1.0
                if signal == "master":
                    A[rows[0], u_index], A[rows[0], v_index] = nu, nv
                else:
                    A[rows[0]] = report
            else:
                A[rows, rows] = 1.0
            if arrive:
                A[held] = A[rows[slot]]  # the packet sent d ticks ago, as this tick leaves it
            else:
                A[held, held] = 1.0
        maps.append((slice(0, size), A))
    return LinearTeleoperation(maps, size, L, h, blocks)


def drift_stability_map(
    config_for: Callable[[float, float], TeleopConfig],
    delays: Sequence[float],
    rates: Sequence[float],
    gains: Sequence[float],
    point: ContactPoint = ContactPoint(),
) -> np.ndarray:
    """Spectral radius (delays x rates x gains) of ``linearize_model_mediated`` with
    ``config_for(delay, rate)`` (a ``TeleopConfig``) and each drift gain."""
    rho = np.zeros((len(delays), len(rates), len(gains)))
    for i, delay in enumerate(delays):
        for j, rate in enumerate(rates):
            config = config_for(delay, rate)
            for k, gain in enumerate(gains):
                rho[i, j, k] = linearize_model_mediated(config, point, gain).spectral_radius()
    return rho


def critical_drift_gain(
    config: TeleopConfig,
    point: ContactPoint = ContactPoint(),
    low: float = 0.0,
    high: float = 20.0,
    tolerance: float = 1e-3,
) -> float:
    """The largest drift gain with spectral radius below 1 (bisection in [low, high]); ``high``
    when the loop is stable there too, NaN when it is unstable at ``low``."""

    def stable(gain):
        return linearize_model_mediated(config, point, gain).spectral_radius() < 1.0

    if not stable(low):
        return math.nan
    if stable(high):
        return high
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return low


def measure_contact_point(
    config: TeleopConfig,
    command: Sequence[float],
    normal: Sequence[float] = (0.0, 1.0),
    delta: float = 0.01,
    settle: float = 4.0,
    log_period: float = 0.002,
) -> ContactPoint:
    """The ``ContactPoint`` of the nonlinear slave of ``config`` (``AddOctArmSlave`` with its
    surface) at ``command`` (3N section coordinates): the slave settles at ``command`` for
    ``settle`` [s], then the command steps by ``delta`` [rad] along ``normal`` in the model's
    section for another ``settle``. With dr(t) the reached bend's change along the normal:
    kappa = 1 - dr(end) / delta, and tau = the integral of 1 - dr(t) / dr(end) over the step
    (the mean response time: a first-order lag's time constant)."""
    from dataclasses import replace

    require_instance("config.channel", config.channel, ModelMediatedChannelConfig)

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
    from scipy.integrate import trapezoid

    from continuum_drake.teleop import AddOctArmSlave

    require_positive("delta", delta)
    require_positive("settle", settle)
    require_positive("log_period", log_period)
    point = ContactPoint(normal=tuple(normal))  # validates the normal
    config = replace(config, with_slave=True)
    k = 3 * config.channel.model_renderer.section
    nu, nv = point.normal
    command = np.asarray(command, dtype=float)
    builder = DiagramBuilder()
    slave = AddOctArmSlave(builder, config)
    source = builder.AddSystem(ConstantVectorSource(command))
    builder.Connect(source.get_output_port(0), slave.slave_controller.GetInputPort("command"))
    builder.Connect(
        builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(0),
        slave.slave_controller.GetInputPort("command_age"),
    )
    logger = LogVectorOutput(slave.octarm.GetOutputPort("section_bends"), builder, log_period)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(settle)
    moved = command.copy()
    moved[k] += delta * nu
    moved[k + 1] += delta * nv
    source.get_mutable_source_value(
        source.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    ).SetFromVector(moved)
    simulator.AdvanceTo(2.0 * settle)
    log = logger.FindLog(simulator.get_context())
    times, bends = log.sample_times(), log.data()
    along = nu * bends[k] + nv * bends[k + 1]
    before = along[times <= settle][-1]
    step = times >= settle
    reached = along[step] - before
    kappa = float(np.clip(1.0 - reached[-1] / delta, 0.0, 1.0))
    tau = 0.0
    if abs(reached[-1]) > 1e-3 * delta:
        tau = float(max(0.0, trapezoid(1.0 - reached / reached[-1], times[step])))
    return ContactPoint(normal=point.normal, kappa=kappa, slave_time_constant=tau)
