"""Delay and stability analysis of the sampled-data teleoperation loop (Fig. 2.7).

The loop is multi-rate: the HaptOct and its impedance display update every h = 0.4 ms
(2.5 kHz), the slave plant every 2 ms, its controller every 4 ms, and the link samples every
96 h (26.04 Hz: 26 Hz rounded to whole haptic periods, as ``analysis_config`` sets it) and
delivers after d = delay / h periods. Drake's ``Linearize`` takes one rate only, so
``linearize_teleoperation`` assembles the loop itself as one linear system at the fastest
rate, time-varying with the period of the slowest schedule (the hyperperiod, 480 h = 0.192 s):

* Drake's ``Linearize`` (AutoDiffXd) of the slave plant (discrete ``PccPlant``), the muscle
  map, the ``SlaveController`` update, the operator and the master kinematics;
* the HaptOct device's semi-implicit Euler step and the impedance display's error, packet
  rate and force laws, which are linear by construction (written from their coefficients);
* each link as a shift register of the packets in flight, read at the tick each packet arrives.

The operating point is the rest configuration with every cable in tension (pretension inside
(0, force_limit), no error deadband, no contact, no slew limiting): there the display is the
linear law F = C_e e + C_de de, and small perturbations stay linear. Stability of the periodic
system is the spectral radius of its monodromy matrix Phi (the product of one hyperperiod's
per-tick maps): the loop's perturbations grow like exp(sigma t), sigma = ln rho(Phi) / T.
All 9 cables and 3 sections are one coupled loop here.

The assembly is checked against Drake itself: ``diagram_jacobian`` converts the whole
teleoperation diagram (every block is scalar-convertible) with ``ToAutoDiffXd`` and runs it
with all its multi-rate events under ``Simulator_[AutoDiffXd]``; the product of the assembled
per-tick maps over the same ticks (``linear_jacobian``) equals that Jacobian to rounding
(``jacobian_mismatch``; tests/analysis/test_analysis.py, ``diagrams/delay_stability.py``).
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Optional, Union

import numpy as np
from pydrake.systems.framework import OutputPortSelection
from pydrake.systems.primitives import Linearize

from continuum_drake.data.run_recording import closing_recorders
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.network import LinkParams
from continuum_drake.params import HAPTIC_RATE
from continuum_drake.teleop import (
    DirectChannelConfig,
    HoldIntent,
    MakeTeleoperation,
    TeleopConfig,
    master_hold,
    slave_model,
)
from continuum_drake.teleop.recording import AddTeleoperationRunRecorder
from continuum_drake.validation import (
    require,
    require_instance,
    require_int,
    require_nonnegative,
    require_positive,
    require_vector,
)

if TYPE_CHECKING:
    from continuum_drake.executors import DaskExecutor, InProcessExecutor, ProcessExecutor


def _check_config(config):
    require_instance("config", config, TeleopConfig)
    if config.sensing != "ground_truth":
        raise ValueError(
            f"sensing must be 'ground_truth' for the linear analysis (the estimators are "
            f"float-only systems), got {config.sensing!r}"
        )
    if config.body_contact is not None:
        raise ValueError(
            "config.body_contact must be None: the linear analysis is of free motion (and "
            "BodyContact is float-only)"
        )
    gains = config.slave_controller
    if gains.law != "pd" or gains.feedforward != "none":
        raise ValueError(
            f"slave_controller: the linear analysis is of the PD loop (2.2.8); law {gains.law!r} "
            f"and feedforward {gains.feedforward!r} are not in its model"
        )
    if any(g != 0.0 for g in config.slave_gravity):
        raise ValueError(
            f"slave_gravity must be zero for the linear analysis (the arm on its table), got "
            f"{config.slave_gravity}"
        )


LINK_TICKS = 96
"""Link period in haptic ticks (2500 / 96 = 26.04 Hz)."""


def analysis_config(
    one_way_delay: float = 0.1,
    C_e: Optional[float] = None,
    C_de: Optional[float] = None,
    pretension: float = 10.0,
    force_limit: float = 20.0,
    duration: float = 4.0,
    **changes: Any,
) -> TeleopConfig:
    """A teleoperation config at the linear operating point: the operator holds the master
    still (the intent offsets the pretension), no plane, no deadband, link at 2500/96 Hz and
    delays rounded to whole haptic ticks."""
    require_nonnegative("one_way_delay", one_way_delay)
    for name, value in (("C_e", C_e), ("C_de", C_de)):
        if value is not None:
            require_nonnegative(name, value)
    require_nonnegative("pretension", pretension)
    require_positive("force_limit", force_limit)
    require_positive("duration", duration)
    impedance = ImpedanceParams(
        C_e=450.0 if C_e is None else C_e,
        C_de=10.0 if C_de is None else C_de,
        pretension=pretension,
        force_limit=force_limit,
        error_deadband=0.0,
        force_rate_limit=1e6,
    )
    h = 1.0 / HAPTIC_RATE
    delay = round(one_way_delay / h) * h
    links = dict(
        master_to_slave=LinkParams(rate=HAPTIC_RATE / LINK_TICKS, delay=delay, seed=0),
        slave_to_master=LinkParams(rate=HAPTIC_RATE / LINK_TICKS, delay=delay, seed=1),
    )
    config = TeleopConfig(experiment="analysis", duration=duration, impedance=impedance, **links)
    intent_q = master_hold()
    intent_q[2::3] += (
        3 * pretension / config.operator.axial_stiffness
    )  # the hand balances the cables' pretension
    return replace(config, intent=HoldIntent(intent_q.tolist()), **changes)


@dataclass
class LinearTeleoperation:
    """The loop as a periodic linear system: x_{k+1} = A_k x_k, k modulo ``period`` ticks."""

    maps: list
    """(rows, matrix) per tick of the hyperperiod: x+[rows] = matrix @ x, other rows held."""
    size: int
    period: int
    h: float
    blocks: dict
    """name -> slice of the state vector."""

    def transition(self, ticks: int) -> np.ndarray:
        """A_{ticks-1} ... A_0: the map from x_0 to x_ticks (``ticks`` an integer >= 0)."""
        require_int("ticks", ticks, 0)
        X = np.eye(self.size)
        for k in range(ticks):
            rows, matrix = self.maps[k % self.period]
            X[rows] = matrix @ X
        return X

    def monodromy(self) -> np.ndarray:
        """Phi = A_{T-1} ... A_0 over one hyperperiod."""
        return self.transition(self.period)

    def step(self, x: Sequence[float], k: int) -> np.ndarray:
        """x_{k+1} from x_k (``x`` of ``size`` finite values, ``k`` an integer tick)."""
        require_int("k", k)
        try:
            x = np.array(x, dtype=float)  # a copy
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"x must be {self.size} finite numbers, got {x!r:.100}") from None
        if x.shape != (self.size,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x must be {self.size} finite numbers, got shape {x.shape}")
        rows, matrix = self.maps[k % self.period]
        x[rows] = matrix @ x
        return x

    def spectral_radius(self) -> float:
        """rho(Phi): the largest eigenvalue magnitude of the monodromy matrix."""
        return float(np.abs(np.linalg.eigvals(self.monodromy())).max())

    def growth_rate(self) -> float:
        """sigma [1/s]: perturbations grow (or decay, < 0) like exp(sigma t)."""
        return math.log(self.spectral_radius()) / (self.period * self.h)


def _linearize(system, context, input_port, output_port=OutputPortSelection.kNoOutput):
    return Linearize(
        system,
        context,
        input_port_index=system.GetInputPort(input_port).get_index(),
        output_port_index=output_port,
    )


def _controller_operating_state(controller):
    """The slave controller's state at the operating point: its default (rest command and
    measurement, rest pressures) with the 'started' flag set, so that rates are filtered."""
    x = (
        controller.CreateDefaultContext()
        .get_discrete_state(controller.controller_state)
        .CopyToVector()
    )
    x[controller.state_layout()["started"]] = 1.0
    return x


def linearize_teleoperation(
    config: TeleopConfig, operating_point: Optional[Sequence[float]] = None
) -> LinearTeleoperation:
    """The Fig. 2.7 loop of ``config`` (an ``analysis_config``) linearised at the operating
    point: ``operating_point`` may give the slave plant's state x_p (default: its rest state).
    Returns a ``LinearTeleoperation``."""
    _check_config(config)
    if operating_point is not None:
        operating_point = require_vector("operating_point", operating_point)
    if config.surface is not None:
        raise ValueError("the linear analysis is of free motion: config.surface must be None")
    if config.impedance.error_deadband != 0:
        raise ValueError("the linear analysis needs impedance.error_deadband = 0")
    if not isinstance(config.channel, DirectChannelConfig) or not config.with_slave:
        raise ValueError(
            "the linear analysis is of the direct channel with the slave: config.channel must be a "
            "DirectChannelConfig and config.with_slave True"
        )
    if not 0 < config.impedance.pretension < config.impedance.force_limit:
        raise ValueError(
            "the linear analysis needs every cable in tension: "
            "0 < impedance.pretension < force_limit"
        )
    for name in ("master_to_slave", "slave_to_master"):
        link = getattr(config, name)
        if link.jitter or link.loss or link.outages:
            raise ValueError(
                f"the linear analysis is of a constant delay: config.{name} must have no jitter, "
                "loss or outages"
            )
    h = 1.0 / config.haptic_rate
    link_ticks = _ticks(1.0 / config.master_to_slave.rate, h, "link period")
    if _ticks(1.0 / config.slave_to_master.rate, h, "link period") != link_ticks:
        raise ValueError("both links must have the same rate")
    d_m2s = _ticks(config.master_to_slave.delay, h, "delay", allow_zero=True)
    d_s2m = _ticks(config.slave_to_master.delay, h, "delay", allow_zero=True)
    plant_ticks = _ticks(config.slave_time_step, h, "slave_time_step")
    controller_ticks = _ticks(1.0 / config.slave_controller.rate, h, "controller period")
    period = math.lcm(link_ticks, plant_ticks, controller_ticks)

    diagram = MakeTeleoperation(config)
    device = diagram.GetSubsystemByName("haptoct_device")
    plant, controller = (
        diagram.GetSubsystemByName("octarm"),
        diagram.GetSubsystemByName("slave_controller"),
    )
    model = plant.model
    n9 = 3 * device.N

    # Drake linearisations of the subsystems, one at a time.
    pc = plant.CreateDefaultContext()
    if operating_point is not None:
        plant.set_configuration(pc, operating_point[: model.nq], operating_point[model.nq :])
    plant.GetInputPort("tau").FixValue(pc, np.zeros(model.nq))
    plant.GetInputPort("external_forces").FixValue(pc, np.zeros(model.nq))
    lp = _linearize(plant, pc, "tau")
    A_p, B_p = lp.A(), lp.B()
    muscles = diagram.GetSubsystemByName("muscles")
    mc = muscles.CreateDefaultContext()
    muscles.get_input_port(0).FixValue(mc, np.full(n9, config.muscles.p_rest))
    D_m = Linearize(muscles, mc).D()
    cc = controller.CreateDefaultContext()
    x_p0 = pc.get_discrete_state(plant.x_state).CopyToVector()
    rest_lengths = model.tendon_lengths(x_p0[: model.nq])
    cc.SetDiscreteState(controller.controller_state, _controller_operating_state(controller))
    rest_command = model.section_bends(x_p0[: model.nq]).ravel()
    controller.GetInputPort("command").FixValue(cc, rest_command)
    controller.GetInputPort("command_age").FixValue(cc, [0.0])
    controller.GetInputPort("muscle_lengths").FixValue(cc, rest_lengths)
    lc = _linearize(controller, cc, "command")
    A_c, B_cmd = lc.A(), lc.B()
    B_len = _linearize(controller, cc, "muscle_lengths").B()
    layout = controller.state_layout()
    pressures_rows, error_rows = layout["pressures"], layout["error"]
    operator = diagram.GetSubsystemByName("operator")
    oc = operator.CreateDefaultContext()
    q_hold = config.intent(0.0)[0]
    operator.GetInputPort("device_configuration").FixValue(oc, q_hold)
    operator.GetInputPort("device_velocity").FixValue(oc, np.zeros(n9))
    force = operator.GetOutputPort("force").get_index()
    D_op_q = _linearize(operator, oc, "device_configuration", force).D()
    D_op_qd = _linearize(operator, oc, "device_velocity", force).D()
    master = diagram.GetSubsystemByName("master_kinematics")
    mkc = master.CreateDefaultContext()
    master.GetInputPort("cable_lengths").FixValue(mkc, device.cable_lengths(q_hold))
    D_mk = (
        _linearize(master, mkc, "cable_lengths", master.GetOutputPort("command").get_index()).D()
        @ device.cable_jacobian
    )
    E = diagram.GetSubsystemByName("error_to_master").D()
    T_p = np.hstack([model.tendon_map, np.zeros((n9, model.nq))])  # muscle lengths from x_p

    # State layout.
    n_buf_m = (d_m2s + link_ticks - 1) // link_ticks + 2
    n_buf_s = (d_s2m + link_ticks - 1) // link_ticks + 2
    sizes = {
        "dev_q": n9,
        "dev_qd": n9,
        "imp_F": n9,
        "imp_last": n9,
        "imp_rate": n9,
        "m2s": n_buf_m * n9,
        "s2m": n_buf_s * n9,
        "ctrl": A_c.shape[0],
        "plant": A_p.shape[0],
    }
    blocks = _layout(sizes, sizes)
    n = sum(sizes.values())

    def sel(name, index=None):
        """Selection matrix of a block (or of buffer entry ``index``)."""
        S = np.zeros((blocks[name].stop - blocks[name].start if index is None else n9, n))
        b = blocks[name]
        if index is None:
            S[:, b] = np.eye(b.stop - b.start)
        else:
            S[:, b.start + index * n9 : b.start + (index + 1) * n9] = np.eye(n9)
        return S

    (keep, gain), Jb = device.step_coefficients(), device.cable_jacobian
    p = config.impedance
    T_link = link_ticks * h

    def buffer_output(name, k, d):
        """Selection of the packet a link holds at tick k (pre-update), or None before any."""
        last_sent = link_ticks * ((k - 1) // link_ticks)
        visible = link_ticks * ((k - max(d, 1)) // link_ticks)
        index = (last_sent - visible) // link_ticks
        return sel(name, index)

    maps = []
    for k in range(period):
        rows, rows_matrix = [], []
        # Device (semi-implicit Euler) with operator and cable forces from pre-update values.
        f_op = D_op_q @ sel("dev_q") + D_op_qd @ sel("dev_qd")
        qd_new = keep[:, None] * sel("dev_qd") + gain[:, None] * (f_op - Jb.T @ sel("imp_F"))
        rows_matrix += [sel("dev_q") + h * qd_new, qd_new]
        rows += [blocks["dev_q"], blocks["dev_qd"]]
        # Impedance: per-packet rate when a new packet shows at the input, then the force law.
        e = E @ buffer_output("s2m", k, d_s2m)
        if (k - max(d_s2m, 1)) % link_ticks == 0:
            rate = (e - sel("imp_last")) / T_link
            last = e
        else:
            rate, last = sel("imp_rate"), sel("imp_last")
        rows_matrix += [p.C_e * e + p.C_de * rate, last, rate]
        rows += [blocks["imp_F"], blocks["imp_last"], blocks["imp_rate"]]
        if k % link_ticks == 0:  # both links sample; shift registers advance
            for name, source, count in (
                ("m2s", D_mk @ sel("dev_q"), n_buf_m),
                ("s2m", sel("ctrl")[error_rows], n_buf_s),
            ):
                entries = [source] + [sel(name, j) for j in range(count - 1)]
                rows_matrix.append(np.vstack(entries))
                rows.append(blocks[name])
        if k % controller_ticks == 0:
            command = buffer_output("m2s", k, d_m2s)
            rows_matrix.append(A_c @ sel("ctrl") + B_cmd @ command + B_len @ T_p @ sel("plant"))
            rows.append(blocks["ctrl"])
        if k % plant_ticks == 0:
            rows_matrix.append(A_p @ sel("plant") + B_p @ D_m @ sel("ctrl")[pressures_rows])
            rows.append(blocks["plant"])
        index = np.concatenate([np.arange(r.start, r.stop) for r in rows])
        maps.append((index, np.vstack(rows_matrix)))
    return LinearTeleoperation(maps, n, period, h, blocks)


SHARED_BLOCKS = ("dev_q", "dev_qd", "imp_F", "imp_last", "imp_rate", "ctrl", "plant")
"""The state blocks of ``LinearTeleoperation`` that are also vector state of the diagram (the
link buffers are the links' abstract queues there)."""
SEEDED_BLOCKS = ("dev_q", "dev_qd", "imp_F", "ctrl", "plant")
"""The blocks whose initial values ``diagram_jacobian`` differentiates by. Not the display's
packet memory (last packet, rate estimate): the linear model is the loop's periodic steady
state, in which a packet arrives every link period from the first tick on, while the diagram
starts with empty links; the linear model's arrivals before the first real one overwrite that
memory with the operating point's value. At zero deviation the two agree from the start."""


def _layout(names, sizes):
    """name -> slice of consecutive blocks of the given sizes, in the order of ``names``."""
    starts = np.cumsum([0] + [sizes[name] for name in names])
    return {name: slice(int(a), int(b)) for name, a, b in zip(names, starts[:-1], starts[1:])}


def diagram_jacobian(
    config: TeleopConfig, ticks: int
) -> tuple[np.ndarray, dict[str, slice], dict[str, slice]]:
    """The AutoDiffXd Jacobian of the whole teleoperation diagram's discrete updates over
    ``ticks`` haptic periods, d x(ticks h) / d x(0), at ``linearize_teleoperation``'s
    operating point.

    The diagram of ``config`` (an ``analysis_config``; the encoder made exact, as the linear
    model assumes) is converted with ``ToAutoDiffXd`` and run by ``Simulator_[AutoDiffXd]``
    with all its multi-rate events, from the operating point with identity derivatives on the
    ``SEEDED_BLOCKS`` states. The links start empty (zero deviation in flight) and the display
    as if a packet had arrived one link period before the first (the linear model's steady
    packet stream). Returns (J, rows, columns): J is d(SHARED_BLOCKS states) /
    d(SEEDED_BLOCKS states); rows and columns map block names to slices of J.
    """
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
    from pydrake.systems.analysis import Simulator_

    require_int("ticks", ticks, 1)
    _check_config(config)
    config = replace(config, quantize_encoder=False)
    h = 1.0 / config.haptic_rate
    link_period = 1.0 / config.slave_to_master.rate
    first_packet = max(_ticks(config.slave_to_master.delay, h, "delay", allow_zero=True), 1) * h
    if first_packet < link_period:
        raise ValueError(
            f"diagram_jacobian needs a slave-to-master delay of at least one link period "
            f"({link_period} s), got {config.slave_to_master.delay} s"
        )
    diagram = MakeTeleoperation(config)
    device, controller, plant = (
        diagram.GetSubsystemByName(name)
        for name in ("haptoct_device", "slave_controller", "octarm")
    )
    n9 = 3 * device.N
    point = {
        "dev_q": master_hold(),
        "dev_qd": np.zeros(n9),
        "imp_F": np.full(n9, config.impedance.pretension),
        "imp_last": np.zeros(n9),
        "imp_rate": np.zeros(n9),
        "ctrl": _controller_operating_state(controller),
        "plant": plant.CreateDefaultContext().get_discrete_state(plant.x_state).CopyToVector(),
    }
    sizes = {name: point[name].size for name in SHARED_BLOCKS}
    rows, columns = _layout(SHARED_BLOCKS, sizes), _layout(SEEDED_BLOCKS, sizes)
    seeds = InitializeAutoDiff(np.concatenate([point[name] for name in SEEDED_BLOCKS])).ravel()
    x = {name: seeds[columns[name]] for name in SEEDED_BLOCKS}
    for name in ("imp_last", "imp_rate"):
        x[name] = np.array([AutoDiffXd(v) for v in point[name]])

    ad = diagram.ToAutoDiffXd()
    context = ad.CreateDefaultContext()
    ad_device, ad_impedance, ad_controller, ad_plant = (
        ad.GetSubsystemByName(name)
        for name in ("haptoct_device", "impedance", "slave_controller", "octarm")
    )

    def sub(system):
        return system.GetMyMutableContextFromRoot(context)

    ad_device.set_state(sub(ad_device), x["dev_q"], x["dev_qd"])
    sub(ad_impedance).SetDiscreteState(ad_impedance.forces_state, x["imp_F"])
    sub(ad_impedance).SetDiscreteState(
        ad_impedance.memory_state,
        np.concatenate([x["imp_last"], x["imp_rate"], [AutoDiffXd(first_packet - link_period)]]),
    )
    sub(ad_controller).SetDiscreteState(ad_controller.controller_state, x["ctrl"])
    sub(ad_plant).SetDiscreteState(ad_plant.x_state, x["plant"])
    Simulator_[AutoDiffXd](ad, context).AdvanceTo(
        ticks * h
    )  # the events at ticks * h wait: ticks updates

    def final(system, group):
        return sub(system).get_discrete_state(group).CopyToVector()

    memory = final(ad_impedance, ad_impedance.memory_state)
    x_final = np.concatenate(
        [
            final(ad_device, ad_device.configuration_state),
            final(ad_device, ad_device.velocity_state),
            final(ad_impedance, ad_impedance.forces_state),
            memory[:n9],
            memory[n9 : 2 * n9],
            final(ad_controller, ad_controller.controller_state),
            final(ad_plant, ad_plant.x_state),
        ]
    )
    J = ExtractGradient(x_final)
    if J.shape[1] < seeds.size:  # no entry depends on the seeds (an empty gradient)
        J = np.hstack([J, np.zeros((J.shape[0], seeds.size - J.shape[1]))])
    return J, rows, columns


def linear_jacobian(linear: LinearTeleoperation, ticks: int) -> np.ndarray:
    """The same Jacobian from the assembled linear model: the product of its first ``ticks``
    per-tick maps, rows ``SHARED_BLOCKS``, columns ``SEEDED_BLOCKS``."""
    require_instance("linear", linear, LinearTeleoperation)
    require_int("ticks", ticks, 0)

    def index(names):
        return np.concatenate(
            [np.arange(linear.blocks[n].start, linear.blocks[n].stop) for n in names]
        )

    return linear.transition(ticks)[np.ix_(index(SHARED_BLOCKS), index(SEEDED_BLOCKS))]


def jacobian_mismatch(
    J_check: np.ndarray,
    J_reference: np.ndarray,
    rows: dict[str, slice],
    columns: dict[str, slice],
) -> dict[tuple[str, str], float]:
    """{(row block, column block): ||J_check - J_reference|| / ||J_reference||}, Frobenius
    norms per block pair so that each unit is compared with its own kind (where the reference
    block is zero: the absolute norm of J_check's)."""
    mismatch = {}
    for r in rows:
        for c in columns:
            reference = J_reference[rows[r], columns[c]]
            difference = np.linalg.norm(J_check[rows[r], columns[c]] - reference)
            scale = np.linalg.norm(reference)
            mismatch[(r, c)] = float(difference / scale) if scale > 0 else float(difference)
    return mismatch


def _ticks(duration, h, name, allow_zero=False):
    ticks = duration / h
    if abs(ticks - round(ticks)) > 1e-6 or (round(ticks) < 1 and not allow_zero):
        raise ValueError(f"{name} ({duration} s) must be a whole number of haptic periods ({h} s)")
    return int(round(ticks))


def simulate_perturbation(
    config: TeleopConfig,
    perturbation: Optional[Sequence[float]] = None,
    duration: Optional[float] = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the nonlinear diagram of ``config`` from the operating point with the master's
    configuration offset by ``perturbation`` (3N)
    (default 0.01 rad on every u and v and 1 mm on every s).
    Returns (times [s], deviation [rad or m]: the largest |q_master - q_hold| at each sample)."""
    _check_config(config)
    if perturbation is not None:
        perturbation = require_vector("perturbation", perturbation, len(master_hold()))
    if duration is not None:
        require_positive("duration", duration)
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    builder = DiagramBuilder()
    loop = builder.AddNamedSystem("teleoperation", MakeTeleoperation(config))
    logger = LogVectorOutput(loop.GetOutputPort("master_configuration"), builder, config.log_period)
    AddTeleoperationRunRecorder(builder, loop, slave_model(config), "perturbation")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    device = loop.GetSubsystemByName("haptoct_device")
    dc = device.GetMyMutableContextFromRoot(context)
    q_hold = master_hold()  # the equilibrium: the hand's offset balances the pretension
    if perturbation is None:
        perturbation = np.tile([0.01, 0.01, 0.001], 3)
    device.set_configuration(dc, q_hold + perturbation)
    impedance = loop.GetSubsystemByName("impedance")
    impedance.GetMyMutableContextFromRoot(context).SetDiscreteState(
        impedance.forces_state, np.full(3 * device.N, config.impedance.pretension)
    )  # start in tension, no jolt
    with closing_recorders(diagram):
        simulator.AdvanceTo(config.duration if duration is None else duration)
    log = logger.FindLog(context)
    deviation = np.abs(log.data().T - q_hold).max(axis=1)
    return log.sample_times(), deviation


def _series(times, deviation):
    """Validated (times, deviation): equal-length 1-D float arrays, finite, times increasing."""
    times = require_vector("times", times, min_size=1)
    deviation = require_vector("deviation", deviation, len(times))
    if np.any(np.diff(times) <= 0):
        raise ValueError("times must be strictly increasing")
    return times, deviation


def envelope(
    times: Sequence[float], deviation: Sequence[float], window: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """(centres, peaks): the largest |deviation| in consecutive windows [s] (``window`` > 0;
    empty arrays when the series is shorter than half a window)."""
    times, deviation = _series(times, deviation)
    require_positive("window", window)
    if (times[-1] - times[0]) / window > 1e7:
        raise ValueError(
            f"window ({window} s) is too short for a series of {times[-1] - times[0]} s "
            "(more than 1e7 windows)"
        )
    edges = np.arange(times[0], times[-1] - window / 2, window)
    centres = edges + window / 2
    peaks = np.array([deviation[(times >= a) & (times < a + window)].max() for a in edges])
    return centres, peaks


def measured_growth_rate(
    times: Sequence[float],
    deviation: Sequence[float],
    start: float,
    stop: float,
    window: float = 0.25,
) -> float:
    """Growth rate [1/s] of the deviation's envelope: the slope of log(peak per window)
    against time over [start, stop] s."""
    require("start", start)
    require("stop", stop, lambda x: x > start, f"a finite number > start ({start})")
    centres, peaks = envelope(times, deviation, window)
    mask = (centres >= start) & (centres <= stop) & (peaks > 0)
    if mask.sum() < 3:
        raise ValueError("fewer than three envelope windows in [start, stop]")
    slope, _ = np.polyfit(centres[mask], np.log(peaks[mask]), 1)
    return float(slope)


def linear_response(
    linear: LinearTeleoperation,
    perturbation: Sequence[float],
    duration: float,
    sample_period: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """(times, deviation) of the linear model from a master perturbation (as
    ``simulate_perturbation`` reports the nonlinear one)."""
    require_instance("linear", linear, LinearTeleoperation)
    dev_q = linear.blocks["dev_q"]
    perturbation = require_vector("perturbation", perturbation, dev_q.stop - dev_q.start)
    require_positive("duration", duration)
    require(
        "sample_period",
        sample_period,
        lambda x: x >= linear.h,
        f"a finite number >= the tick h ({linear.h} s)",
    )
    x = np.zeros(linear.size)
    x[linear.blocks["dev_q"]] = perturbation
    every = int(round(sample_period / linear.h))
    times, deviation = [], []
    for k in range(int(round(duration / linear.h)) + 1):
        if k % every == 0:
            times.append(k * linear.h)
            deviation.append(np.abs(x[linear.blocks["dev_q"]]).max())
        x = linear.step(x, k)
    return np.array(times), np.array(deviation)


def validate_point(
    config: TeleopConfig, perturbation: Sequence[float], start: float, stop: float
) -> dict[str, Any]:
    """Linear prediction vs nonlinear simulation at one point: returns dict with sigma (from
    rho(Phi)), the envelope rates of the linear and the nonlinear responses over
    [start, stop] s, and the two stability verdicts."""
    _check_config(config)
    perturbation = require_vector("perturbation", perturbation, len(master_hold()))
    require_nonnegative("start", start)
    require("stop", stop, lambda x: x > start, f"a finite number > start ({start})")
    linear = linearize_teleoperation(config)
    sigma = linear.growth_rate()
    t_lin, d_lin = linear_response(linear, perturbation, stop + 0.25)
    t_nl, d_nl = simulate_perturbation(config, perturbation, stop + 0.25)
    measured = measured_growth_rate(t_nl, d_nl, start, stop)
    return {
        "sigma_linear": sigma,
        "envelope_rate_linear": measured_growth_rate(t_lin, d_lin, start, stop),
        "envelope_rate_nonlinear": measured,
        "stable_linear": sigma < 0,
        "stable_nonlinear": measured < 0,
        "times": t_nl,
        "deviation_nonlinear": d_nl,
        "deviation_linear": d_lin[: len(t_nl)],
    }


class SweepError(ValueError):
    """Some points of a sweep failed: ``failures`` (``executors.CaseFailure``, each with its
    case's parameters) and the partial ``results`` (NaN at the failed points)."""

    def __init__(self, failures, results):
        self.failures, self.results = failures, results
        lines = "; ".join(f"{f.case[0]}: {f.error}" for f in failures[:5])
        super().__init__(f"{len(failures)} sweep point(s) failed: {lines}")


def stability_point(case: tuple[Any, TeleopConfig]) -> tuple[float, float]:
    """(rho, sigma) of one ``(label, TeleopConfig)`` case: the work of one ``delay_stability_map``
    grid point (module level, so that worker processes can run it)."""
    linear = linearize_teleoperation(case[1])
    rho = linear.spectral_radius()
    return rho, math.log(rho) / (linear.period * linear.h)


def delay_stability_map(
    config_for: Callable[[float, float], TeleopConfig],
    one_way_delays: Sequence[float],
    gains: Sequence[float],
    executor: Optional[Union["InProcessExecutor", "ProcessExecutor", "DaskExecutor"]] = None,
    progress: Optional[Callable[[int, int], Any]] = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Spectral radius rho(Phi) (per hyperperiod) over a grid.

    ``config_for(delay, gain)`` returns the analysis config of one grid point (for example
    ``lambda d, g: analysis_config(d, C_e=g)``; it runs here, the linearisations on
    ``executor``: an ``executors`` executor, default in-process; ``progress(done, total)`` as
    points finish). Returns (rho, sigma) arrays of shape (len(one_way_delays), len(gains));
    sigma [1/s] the growth rates. Failed points raise ``SweepError`` after every point has
    run, with the failures' (delay, gain) and the other points' results.
    """
    from continuum_drake.executors import CaseFailure, InProcessExecutor, failures

    if not callable(config_for):
        raise ValueError(
            f"config_for must be a callable (delay, gain) -> TeleopConfig, got {config_for!r:.100}"
        )
    one_way_delays = require_vector(
        "one_way_delays",
        one_way_delays,
        condition=lambda x: x >= 0,
        accepted="finite delays >= 0 [s]",
        min_size=1,
    )
    gains = require_vector("gains", gains, accepted="finite numbers", min_size=1)
    cases = [((float(d), float(g)), config_for(d, g)) for d in one_way_delays for g in gains]
    executor = InProcessExecutor() if executor is None else executor
    results = executor.map(stability_point, cases, progress)
    shape = (len(one_way_delays), len(gains))
    values = np.array(
        [(math.nan, math.nan) if isinstance(r, CaseFailure) else r for r in results]
    ).reshape(*shape, 2)
    rho, sigma = values[..., 0], values[..., 1]
    if failures(results):
        raise SweepError(failures(results), (rho, sigma))
    return rho, sigma


def critical_value(values: Sequence[float], rho: Sequence[float]) -> Optional[float]:
    """The first value along a 1-D sweep where rho crosses 1 (linear interpolation in log rho),
    or None if the sweep never crosses from below 1 to 1 or above.

    ``values`` is a strictly monotonic (increasing or decreasing) sequence of at least 2 finite
    numbers; ``rho`` the spectral radius at each (finite, >= 0), as many. "Crosses" means
    rho[k - 1] < 1 <= rho[k]: the answer lies in [values[k - 1], values[k]] (values[k] when
    rho[k - 1] = 0, the limit of the log interpolation). None therefore means either every rho
    is < 1 (stable over the whole sweep) or rho >= 1 from the first value on (no stable start);
    ``rho[0] < 1`` tells which. Anything else raises ``ValueError`` naming the argument.
    """
    values = require_vector("values", values, min_size=2)
    rho = require_vector(
        "rho", rho, len(values), lambda x: x >= 0, "finite spectral radii >= 0, one per value"
    )
    if not (np.all(values[1:] > values[:-1]) or np.all(values[1:] < values[:-1])):
        raise ValueError(f"values must be strictly increasing or strictly decreasing, got {values}")
    for k in range(1, len(values)):
        if rho[k - 1] < 1.0 <= rho[k]:
            if rho[k - 1] == 0.0:
                return float(values[k])
            a, b = math.log(rho[k - 1]), math.log(rho[k])
            f = -a / (b - a)  # in (0, 1]: a < 0 <= b
            return float((1.0 - f) * values[k - 1] + f * values[k])  # no overflow for finite values
    return None
