"""The project's benchmarks: ``make bench`` (``python -m continuum_drake.tools.bench``).

Writes ``out/bench.json``::

    {"machine": "<cpu model, cores>",
     "results": [{"name": str, "value": float, "unit": str,
                  "reference": str or null, "ratio": float or null}]}

and prints it as a table. Speed is reported as an absolute figure on the machine named in
the file and, where a reference exists, as a ratio against it measured in the same process.
Each benchmark is a function returning a list of result dicts; add new ones to BENCHMARKS.
"""

import argparse
import itertools
import json
import os
import platform
import re
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

if TYPE_CHECKING:
    from continuum_drake.hardware.client import LinkErrors


def machine_description() -> str:
    """CPU model and core count, e.g. "AMD EPYC, 2 cores"."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def result(
    name: str,
    value: float,
    unit: str,
    reference: Optional[str] = None,
    ratio: Optional[float] = None,
) -> dict[str, Any]:
    """One benchmark entry; value and ratio must be finite numbers."""
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"benchmark {name}: value is not finite ({value})")
    if ratio is not None:
        ratio = float(ratio)
        if not np.isfinite(ratio):
            raise ValueError(f"benchmark {name}: ratio is not finite ({ratio})")
    return {"name": name, "value": value, "unit": unit, "reference": reference, "ratio": ratio}


def time_per_call(function: Callable[[], Any], min_time: float = 0.2, repeats: int = 5) -> float:
    """Best-of-``repeats`` seconds per call of ``function()``, each repeat >= min_time [s]."""
    function()
    calls = 1
    while True:
        start = time.perf_counter()
        for _ in range(calls):
            function()
        elapsed = time.perf_counter() - start
        if elapsed >= min_time / repeats:
            break
        calls *= 2
    best = elapsed / calls
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def bench_kinematics() -> list[dict[str, Any]]:
    """allen_transform per call, float and AutoDiffXd, against Drake's own rotation algebra."""
    from pydrake.autodiffutils import InitializeAutoDiff
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix

    from continuum_drake.kinematics import allen_transform

    u, v, s = 0.3, -0.5, 0.19
    theta = np.hypot(u, v)
    axis = np.array([u, v, 0.0]) / theta
    position = np.array(
        [
            -(np.cos(theta) - 1) / theta**2 * s * v,
            (np.cos(theta) - 1) / theta**2 * s * u,
            np.sin(theta) / theta * s,
        ]
    )

    def drake_reference():
        return RigidTransform(RotationMatrix(AngleAxis(theta, axis)), position).GetAsMatrix4()

    np.testing.assert_allclose(drake_reference(), allen_transform(u, v, s), atol=1e-12)
    t_float = time_per_call(lambda: allen_transform(u, v, s))
    t_drake = time_per_call(drake_reference)
    x = InitializeAutoDiff(np.array([u, v, s])).ravel()
    t_ad = time_per_call(lambda: allen_transform(*x))
    return [
        result(
            "allen_transform_us",
            1e6 * t_float,
            "us/call",
            "Drake RigidTransform(RotationMatrix(AngleAxis)) from Python",
            t_float / t_drake,
        ),
        result(
            "allen_transform_autodiff_us",
            1e6 * t_ad,
            "us/call",
            "allen_transform (float)",
            t_ad / t_float,
        ),
    ]


def bench_pcc() -> list[dict[str, Any]]:
    """Experiment 4 (2 sections x 2 segments, 8 DoF) and the 3-section extensible OctArm.

    Real-time factors with the experiments' default integrator; the 2-section run is checked
    against an error-controlled reference (runge_kutta3, accuracy 1e-8) at every logged
    sample, and timed against the same experiment on make_multibody_diagram.
    """
    from pydrake.systems.analysis import SimulatorConfig

    from continuum_drake.experiments.pcc_steps import (
        TABLE_3_2,
        build_experiment_diagram,
        every_section_step,
        run_experiment,
        simulate,
    )
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel, default_simulator_config

    experiment = TABLE_3_2[3]
    reference = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.01
    )
    _, t_ref, x_ref, _ = run_experiment(experiment, simulator_config=reference)

    def best_of(plant, repeats=3):
        best = None
        for _ in range(repeats):
            model, t, x, stats = run_experiment(experiment, plant=plant)
            if best is None or stats["real_time_factor"] > best[1]["real_time_factor"]:
                best = (x, stats)
        return best

    x_pcc, pcc = best_of("pcc")
    _, mbp = best_of("multibody")
    if x_pcc.shape != x_ref.shape:
        raise RuntimeError("reference and benchmark runs logged different sample counts")
    error = np.abs(x_pcc[:, :8] - x_ref[:, :8]).max()
    default = default_simulator_config()
    settings = (
        f"{default.integration_scheme}, accuracy {default.accuracy:g}, "
        f"max step {default.max_step_size:g} s"
    )

    model3 = PccModel(OCTARM, 2, extensible=True)
    best3 = 0.0
    for _ in range(3):
        diagram, logger = build_experiment_diagram(model3, every_section_step(model3, 1.0, 2.0))
        best3 = max(best3, simulate(diagram, logger, 20.0)[2]["real_time_factor"])
    return [
        result(
            "pcc_rtf_2section",
            pcc["real_time_factor"],
            "sim s / wall s",
            f"target >= 20; {settings}; {pcc['steps']} integrator steps over the 20 s",
        ),
        result(
            "pcc_rtf_2section_max_error_rad",
            error,
            "rad",
            "max |q - q_ref| over the trajectory; reference runge_kutta3 accuracy 1e-8",
        ),
        result(
            "pcc_rtf_2section_vs_multibody",
            pcc["real_time_factor"] / mbp["real_time_factor"],
            "ratio",
            "make_multibody_diagram, same integrator "
            f"({mbp['real_time_factor']:.1f} x real time); target >= 0.5",
            pcc["real_time_factor"] / mbp["real_time_factor"],
        ),
        result(
            "pcc_rtf_3section_extensible",
            best3,
            "sim s / wall s",
            "OCTARM preset, 2 segments/section, 1 N m v-step on every section + 2 N axial; "
            "target >= 50",
        ),
    ]


def bench_newton_euler() -> list[dict[str, Any]]:
    """PccModel.inverse_dynamics (Algorithm 1, Python) against
    MultibodyPlant.CalcInverseDynamics."""
    from pydrake.multibody.tree import MultibodyForces

    from continuum_drake.params import OCTARM_CH3
    from continuum_drake.pcc import PccModel
    from continuum_drake.pcc.multibody_chain import internal_plant

    model = PccModel(OCTARM_CH3)
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.standard_normal(8) for _ in range(3))
    plant = internal_plant(model)
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, np.concatenate([q, qd]))
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)  # gravity
    tau_drake = plant.CalcInverseDynamics(context, qdd, forces)
    tau_ne = model.inverse_dynamics(q, qd, qdd) - model.elastic_forces(q) - model.damping_forces(qd)
    np.testing.assert_allclose(tau_ne, tau_drake, atol=1e-12)
    t_ne = time_per_call(lambda: model.inverse_dynamics(q, qd, qdd))
    t_drake = time_per_call(lambda: plant.CalcInverseDynamics(context, qdd, forces))
    return [
        result(
            "newton_euler_inverse_dynamics_us",
            1e6 * t_ne,
            "us/call",
            "MultibodyPlant.CalcInverseDynamics (C++, from Python), 8 DoF",
            t_ne / t_drake,
        )
    ]


def bench_estimator() -> list[dict[str, Any]]:
    """Minimum-energy estimator (Ch. 3.3): sequential (2 sections) and joint (3 sections)."""
    from continuum_drake.estimator import CurvatureEstimator
    from continuum_drake.params import OCTARM_CH3
    from continuum_drake.pcc import PccModel

    model = PccModel(OCTARM_CH3)
    bends = np.array([[0.35, 0.6], [-0.8, 0.9]])  # spatial bends in both sections
    ours = CurvatureEstimator(model, "sequential")
    reference = CurvatureEstimator(model, "sequential", solver="nelder-mead")
    q_ours, q_ref = ours.estimate(bends)[0], reference.estimate(bends)[0]
    agreement = np.abs(q_ours - q_ref).max()
    if agreement > 1e-8:
        raise RuntimeError(f"Nelder-Mead and Newton splits differ by {agreement:.1e} rad")
    t_ours = time_per_call(lambda: ours.estimate(bends))
    t_ref = time_per_call(lambda: reference.estimate(bends))

    model3 = PccModel((OCTARM_CH3[0], OCTARM_CH3[0], OCTARM_CH3[1]))
    bends3 = np.array([[0.2, 0.3], [-0.4, 0.1], [0.6, 0.6]])
    joint = CurvatureEstimator(model3, "joint")
    q3 = joint.estimate(bends3)[0]
    t_joint = time_per_call(lambda: joint.estimate(bends3))
    t_warm = time_per_call(lambda: joint.estimate(bends3, warm_start=q3))
    return [
        result(
            "estimator_sequential_us",
            1e6 * t_ours,
            "us/estimate",
            "2 sections, spatial bends, tolerance 1e-9 N m",
        ),
        result(
            "estimator_speedup_vs_nelder_mead",
            t_ref / t_ours,
            "ratio",
            f"scipy Nelder-Mead on eq. 3.57 per section ({1e6 * t_ref:.0f} us), splits agree to "
            f"{agreement:.0e} rad; target >= 20",
            t_ref / t_ours,
        ),
        result(
            "estimator_joint_us",
            1e6 * t_joint,
            "us/estimate",
            "3 sections, cold start; target <= 2000",
        ),
        result(
            "estimator_joint_warm_us",
            1e6 * t_warm,
            "us/estimate",
            "3 sections, warm-started at the answer",
        ),
    ]


def bench_dynamic_estimator() -> list[dict[str, Any]]:
    """One update of the dynamic state estimator (``sensing.PccKalmanFilter``: predict, then
    fuse encoders, gyros and accelerometers) on the OctArm, 3 sections x 2 segments, beside the
    minimum-energy estimator of 3.3 on the same model and bends."""
    from continuum_drake.estimator import CurvatureEstimator
    from continuum_drake.params import OCTARM
    from continuum_drake.pcc import PccModel
    from continuum_drake.sensing import PccKalmanFilter, SensorKinematics, SensorSuiteConfig

    model = PccModel(OCTARM)
    suite = SensorSuiteConfig()
    kalman = PccKalmanFilter(model, suite)
    context = kalman.CreateDefaultContext()
    rng = np.random.default_rng(0)
    q, qd = rng.normal(0, 0.2, model.nq), rng.normal(0, 0.3, model.nq)
    kin = SensorKinematics(model)
    scratch = kin.scratch()
    readings = {
        "encoders": model.tendon_lengths(q),
        "gyros": kin.gyros(scratch, q, qd),
        "accelerometers": kin.static_specific_forces(scratch, q),
    }
    kalman.GetInputPort("tau").FixValue(context, np.zeros(model.nq))
    for channel in kalman.channels:
        kalman.GetInputPort(channel).FixValue(context, readings[channel])
        kalman.GetInputPort(f"{channel}_sequence").FixValue(context, [1.0])  # new: fused
    updated = kalman.AllocateDiscreteVariables()
    sequence = [1.0]

    def update():
        # New readings every call (the posterior, a cache entry, is computed afresh) and the
        # update kept, as in a run (gravity's stiffness is refreshed every fifth).
        sequence[0] += 1.0
        for channel in kalman.channels:
            kalman.GetInputPort(f"{channel}_sequence").FixValue(context, sequence)
        kalman.CalcForcedDiscreteVariableUpdate(context, updated)
        context.get_mutable_discrete_state().SetFrom(updated)

    static = CurvatureEstimator(model, "joint")
    bends = model.section_bends(q)
    # Interleaved, best of three each: this shared VM's speed changes within seconds.
    t_update, t_static = np.inf, np.inf
    for _ in range(3):
        t_update = min(t_update, time_per_call(update))
        t_static = min(t_static, time_per_call(lambda: static.estimate(bends)))
    period_us = 1e6 / 250.0
    from continuum_drake.experiments.estimation_tracking import EstimationStudy, run_study

    study = EstimationStudy(experiments=[7], smoother_experiments=[])
    runs = run_study(study, progress=None)[0]["exp7"]
    wrong = {name: s for name, s in runs.items() if name != "plant_model"}
    worst = min(wrong, key=lambda name: wrong[name]["static_over_dynamic"])
    ratio = wrong[worst]["static_over_dynamic"]
    return [
        result(
            "dynamic_estimator_rms_ratio",
            ratio,
            "ratio",
            f"experiment 7 ({study.duration:g} s after the step), noisy sensors, the worse of "
            f"stiffness and mass +-20 % ({worst}): static estimator "
            f"{1e3 * wrong[worst]['static_rms_orientation_error_rad']:.1f} mrad RMS orientation "
            f"error over the filter's {1e3 * wrong[worst]['rms_orientation_error_rad']:.1f}; "
            f"target >= 3",
            ratio,
        ),
        result(
            "dynamic_estimator_update_us",
            1e6 * t_update,
            "us/update",
            f"3 sections x 2 segments, encoders + gyros + accelerometers, the mean of successive "
            f"updates; the 250 Hz controller's period is {period_us:.0f} us; target <= 1000",
            1e6 * t_update / period_us,
        ),
        result(
            "dynamic_estimator_vs_static_estimate",
            t_update / t_static,
            "ratio",
            f"one filter update over one minimum-energy estimate (joint, cold start, "
            f"{1e6 * t_static:.0f} us) on the same model",
            t_update / t_static,
        ),
    ]


def bench_teleoperation() -> list[dict[str, Any]]:
    """Experiment 3 ("unknown_obstacle") with 0.1 s one-way delay: 9-DoF extensible slave,
    2.5 kHz impedance loop, 26 Hz link. Also the discrete slave's accuracy: the same run with
    a continuous slave (runge_kutta3, 0.1 ms fixed steps) as reference, over the whole run."""
    from pydrake.systems.analysis import SimulatorConfig

    from continuum_drake.experiments.teleoperation import run_teleoperation

    best = None
    for _ in range(2):
        run = run_teleoperation("unknown_obstacle", one_way_delay=0.1)
        if best is None or run.real_time_factor > best.real_time_factor:
            best = run
    reference = run_teleoperation(
        "unknown_obstacle",
        one_way_delay=0.1,
        slave_time_step=0.0,
        simulator_config=SimulatorConfig(
            integration_scheme="runge_kutta3", max_step_size=1e-4, use_error_control=False
        ),
    )
    nq = best.model.nq
    error = np.abs(
        best.signals["slave_state"][:, :nq] - reference.signals["slave_state"][:, :nq]
    ).max()
    return [
        result(
            "teleop_rtf",
            best.real_time_factor,
            "sim s / wall s",
            f"unknown_obstacle, 0.1 s delay, {best.config.duration:g} s; target >= 2",
        ),
        result(
            "teleop_slave_max_error_rad",
            error,
            "rad / m",
            "discrete slave (2 ms) vs continuous runge_kutta3 at 0.1 ms, max over the run",
        ),
        result(
            "teleop_obstacle_direction_error_deg",
            best.summary["obstacle_direction_error_deg"],
            "deg",
            "target <= 15",
        ),
        result(
            "teleop_contact_force_fraction",
            best.summary["contact_force_fraction"],
            "fraction",
            "target >= 0.7",
        ),
    ]


def bench_contact() -> list[dict[str, Any]]:
    """Contact along the whole body (docs/contact.md): experiment 3 with its plane as a Drake box
    through ``contact.BodyContact``, in real-time factor over today's ``PlanarSurface`` run
    (interleaved, best of two each)."""
    from continuum_drake.experiments.contact import (
        GraspStudy,
        plane_as_box,
        run_grasp,
        wrap_equilibrium_vs_mujoco,
    )
    from continuum_drake.experiments.teleoperation import experiment_config, run_config

    planar_config = experiment_config("unknown_obstacle", 0.1)
    box_config = plane_as_box(planar_config)
    planar, box = 0.0, None
    for _ in range(2):
        planar = max(planar, run_config(planar_config).real_time_factor)
        run = run_config(box_config)
        if box is None or run.real_time_factor > box.real_time_factor:
            box = run
    wrap = wrap_equilibrium_vs_mujoco()
    study = GraspStudy()
    grasp = run_grasp(study)
    if grasp["holding_force_N"] is None:
        raise RuntimeError("bench_contact: the grasped object did not slip within the study")
    return [
        result(
            "contact_rtf",
            box.real_time_factor,
            "sim s / wall s",
            f"experiment 3 (0.1 s delay) with the plane as a box through BodyContact, over the "
            f"PlanarSurface run ({planar:.3g} x); target ratio >= 0.5",
            box.real_time_factor / planar,
        ),
        result(
            "contact_box_obstacle_direction_error_deg",
            box.summary["obstacle_direction_error_deg"],
            "deg",
            "experiment 3 through BodyContact; target <= 15 (as the plane's)",
        ),
        result(
            "wrap_equilibrium_error_vs_mujoco",
            wrap["error_rad"],
            "rad",
            f"OctArm 3 x 4 at rest round a 6 cm cylinder (frictionless, 2 N m per joint), "
            f"largest joint difference from MuJoCo's twin; contacts "
            f"{','.join(wrap['contacts_drake'])} vs {','.join(wrap['contacts_mujoco'])}; "
            "target <= 0.02",
        ),
        result(
            "grasp_holding_force_N",
            grasp["holding_force_N"],
            "N",
            f"the pull (with the weight) at which a {200 * grasp['radius']:.0f} cm cylinder slips "
            f"from the OctArm's wrap, mu = {study.friction:g}; ratio over the static wrap's "
            f"Coulomb bound mu sum N = {grasp['closed_form_N']:.3g} N; target ratio within 0.8-1.2",
            grasp["holding_force_N"] / grasp["closed_form_N"],
        ),
    ]


_FIRST_RUN = """
import json, time
from continuum_drake.experiments.pcc_steps import TABLE_3_2, run_experiment
start = time.perf_counter()
run_experiment(TABLE_3_2[3])
print(json.dumps({"seconds": time.perf_counter() - start}))
"""


def bench_first_run() -> list[dict[str, Any]]:
    """A fresh process's first experiment-4 run (20 s simulated) with the compiled plant: with
    an empty numba cache (``NUMBA_CACHE_DIR`` a new folder: the kernels compile) and again with
    the cache that run left (they load); each timed inside the process, imports excluded but
    numba's included (the plant imports it)."""
    import subprocess
    import tempfile

    seconds = {}
    with tempfile.TemporaryDirectory() as cache:
        environment = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for name in ("cold", "warm"):
            done = subprocess.run(
                [sys.executable, "-c", _FIRST_RUN],
                env=environment,
                capture_output=True,
                text=True,
                timeout=600,
                check=True,
            )
            seconds[name] = json.loads(done.stdout.strip().splitlines()[-1])["seconds"]
    return [
        result(
            "numba_first_run_s",
            seconds["cold"],
            "s",
            f"a fresh process's first experiment-4 run (20 s simulated), its kernels compiled "
            f"into an empty numba cache; with that cache, the next process's first run took "
            f"{seconds['warm']:.2f} s (ratio); target <= 5",
            seconds["warm"] / seconds["cold"],
        )
    ]


def bench_model_based_control() -> list[dict[str, Any]]:
    """The proximal section's peak bend during a 1 rad distal step of the OctArm slave, with the
    reaction-cancelling feed-forward over without; the adaptive feed-forward's mass estimates
    20 s into a sweep from a 30 % wrong start (``experiments.model_based_control``)."""
    from dataclasses import replace

    from continuum_drake.experiments.model_based_control import (
        distal_step,
        kmf_path_tracking,
        sweep_tracking,
        tendril_distal_step,
        tendril_path_tracking,
        tendril_sweep_estimates,
        tip_path_tracking,
    )
    from continuum_drake.teleop import TeleopConfig

    without, cancelled = distal_step("none"), distal_step("reaction_cancelling")
    ratio = cancelled["proximal_peak_rad"] / without["proximal_peak_rad"]
    off = {}
    for mass, stiffness in ((1.2, 0.8), (0.8, 1.2)):
        peaks = [
            distal_step(feedforward, mass_scale=mass, stiffness_scale=stiffness)[
                "proximal_peak_rad"
            ]
            for feedforward in ("none", "reaction_cancelling")
        ]
        off[(mass, stiffness)] = peaks[1] / peaks[0]
    adaptive = {}
    for start, sensing in ((0.7, "ground_truth"), (1.3, "ground_truth"), (0.7, "estimated")):
        # The x1.3 start is wrong in the stiffnesses too (x1.3).
        config = replace(TeleopConfig(surface=None), sensing=sensing)
        stiffness = 1.3 if start > 1.0 else 1.0
        run = sweep_tracking("adaptive", 20.0, start, stiffness, config=config)
        adaptive[(start, sensing)] = run
    errors = {key: float(run["mass_error"][-1].max()) for key, run in adaptive.items()}
    truth = errors[(0.7, "ground_truth")]
    pd_alone = sweep_tracking("none", 20.0, mass_scale=0.7)["tracking_rms_rad"]
    tracked = adaptive[(0.7, "ground_truth")]["tracking_rms_rad"]
    mpc = tip_path_tracking("mpc", "lemniscate", 20.0)
    pd_path = tip_path_tracking("pd", "lemniscate", 20.0)
    kmf = kmf_path_tracking("lemniscate")
    tendril = {law: tendril_path_tracking(law, "circle", 20.0) for law in ("pd", "mpc")}
    tendril_noisy = tendril_path_tracking("mpc", "circle", 20.0, "sensor_noise")
    tendril_steps = {
        (c, cond): tendril_distal_step(c, condition=cond)["proximal_peak_rad"]
        for c in ("pd", "reaction_cancelling")
        for cond in ("nominal", "model_error", "sensor_noise")
    }
    tendril_rc = {
        cond: tendril_steps[("reaction_cancelling", cond)] / tendril_steps[("pd", cond)]
        for cond in ("nominal", "model_error", "sensor_noise")
    }
    tendril_adaptive = tendril_sweep_estimates(20.0)
    return [
        result(
            "reaction_cancel_ratio",
            ratio,
            "ratio",
            f"proximal peak bend during a 1 rad distal V step (slew-limited, 3 s): "
            f"{1e3 * cancelled['proximal_peak_rad']:.2f} mrad with ReactionCancelling over "
            f"{1e3 * without['proximal_peak_rad']:.2f} mrad with the PD alone (the plant's state, "
            f"the controller's model exact); target <= 0.2",
            ratio,
        ),
        result(
            "reaction_cancel_ratio_model_error",
            max(off.values()),
            "ratio",
            "the same with the controller's model (the PD's spring feed-forward and the "
            "cancelling) 20% off the plant, over the PD alone with that model: "
            + ", ".join(f"mass x{m:g} stiffness x{k:g}: {r:.3f}" for (m, k), r in off.items())
            + " (the larger shown)",
            max(off.values()),
        ),
        result(
            "adaptive_mass_error_20s",
            truth,
            "ratio",
            "largest relative error of a section's estimated mass 20 s into the OctArm sweep "
            "(AdaptiveFeedforward, the plant's state), the model's masses 0.7 times the "
            "plant's at the start; "
            + ", ".join(
                f"start x{start:g} ({sensing}): {errors[(start, sensing)]:.3f}"
                for start, sensing in adaptive
            )
            + "; target <= 0.1 (stiffness estimates within "
            + f"{max(float(r['stiffness_error'][-1].max()) for r in adaptive.values()):.4f}, "
            + "the x1.3 start's stiffnesses 1.3 times the plant's too)",
            truth,
        ),
        result(
            "adaptive_tracking_rms_ratio",
            tracked / pd_alone,
            "ratio",
            f"RMS bend error over the sweep's last 10 s: {tracked:.4f} rad with the adaptive "
            f"feed-forward over {pd_alone:.4f} rad with the PD alone (the model's masses x0.7)",
            tracked / pd_alone,
        ),
        result(
            "mpc_tip_rms_ratio_vs_kmf",
            mpc["rms_m"] / kmf["rms_m"],
            "ratio",
            f"tip RMS distance to the 4.2.5 lemniscate (the OctArm hanging): "
            f"{1e3 * mpc['rms_m']:.2f} mm with PredictiveController (one 20 s lap of section "
            f"commands solved for the path, the exact model on the plant's state) over "
            f"{1e3 * kmf['rms_m']:.2f} mm with KMF (3 DoF, ideal camera, "
            f"{kmf['goals_reached']} of {len(kmf['path'])} goals in {kmf['simulated_s']:.0f} s); "
            f"the PD: {1e3 * pd_path['rms_m']:.2f} mm; target <= 0.33",
            mpc["rms_m"] / kmf["rms_m"],
        ),
        result(
            "mpc_solve_ms_p99",
            mpc["solve_ms_p99"],
            "ms",
            f"99th percentile of the QP solve's wall time at 250 Hz on that lap (OSQP; median "
            f"{mpc['solve_ms_p50']:.2f} ms; the whole loop with MPC ran at "
            f"{mpc['real_time_factor']:.2f} x real time, with the PD at "
            f"{pd_path['real_time_factor']:.2f} x); target <= 4",
        ),
        result(
            "tendril_mpc_tip_rms_ratio",
            tendril["mpc"]["rms_m"] / tendril["pd"]["rms_m"],
            "ratio",
            f"the Tendril's tip RMS distance to its circle (one 20 s lap, tension control): "
            f"{1e3 * tendril['mpc']['rms_m']:.2f} mm with PredictiveController of the tensions "
            f"over {1e3 * tendril['pd']['rms_m']:.2f} mm with the TendonController; its QP's "
            f"p99 {tendril['mpc']['solve_ms_p99']:.2f} ms; effort (RMS tension / max) "
            f"{tendril['mpc']['effort']:.3f} against {tendril['pd']['effort']:.3f}",
            tendril["mpc"]["rms_m"] / tendril["pd"]["rms_m"],
        ),
        result(
            "tendril_mpc_noisy_tip_rms_ratio",
            tendril_noisy["rms_m"] / tendril["pd"]["rms_m"],
            "ratio",
            f"the same MPC on the TendonStateEstimator's state from noisy load cells (0.05 N) and "
            f"encoders (2 um): {1e3 * tendril_noisy['rms_m']:.2f} mm over the TendonController's "
            f"{1e3 * tendril['pd']['rms_m']:.2f} mm (exact sensors); effort "
            f"{tendril_noisy['effort']:.3f}",
            tendril_noisy["rms_m"] / tendril["pd"]["rms_m"],
        ),
        result(
            "tendril_reaction_cancel_ratio",
            tendril_rc["nominal"],
            "ratio",
            f"the Tendril's experiment 1 (a 0.6 rad distal V step, 3 s): proximal peak "
            f"{1e3 * tendril_steps[('reaction_cancelling', 'nominal')]:.2f} mrad with "
            f"ReactionCancelling on the proximal tendons over "
            f"{1e3 * tendril_steps[('pd', 'nominal')]:.2f} mrad with the TendonController "
            f"alone; model 20% off: {tendril_rc['model_error']:.3f}; on the tendons' noisy "
            f"state estimate: {tendril_rc['sensor_noise']:.3f}",
            tendril_rc["nominal"],
        ),
        result(
            "tendril_adaptive_mass_error_20s",
            float(tendril_adaptive["mass_error"][-1].max()),
            "ratio",
            "largest relative error of a Tendril section's estimated mass 20 s into its sweep "
            "(AdaptiveFeedforward on the tensions, the plant's state, a x0.7 start): per "
            "section "
            + ", ".join(f"{e:.3f}" for e in tendril_adaptive["mass_error"][-1])
            + "; stiffnesses within "
            + f"{float(tendril_adaptive['stiffness_error'][-1].max()):.4f}",
            float(tendril_adaptive["mass_error"][-1].max()),
        ),
    ]


def bench_control_cost() -> list[dict[str, Any]]:
    """What each model-based controller costs: the real-time factor of one 20 s lap (the OctArm
    hanging on the lemniscate, the Tendril round its circle) with it, over the same lap with
    today's controller, in the same process."""
    from continuum_drake.experiments.model_based_control import (
        CONTROLLERS,
        tendril_path_tracking,
        tip_path_tracking,
    )

    results = []
    for robot, track, path_name in (
        ("octarm", tip_path_tracking, "lemniscate"),
        ("tendril", tendril_path_tracking, "circle"),
    ):
        rtf = {c: track(c, path_name, 20.0)["real_time_factor"] for c in CONTROLLERS}
        for controller in ("reaction_cancelling", "adaptive", "mpc"):
            ratio = rtf[controller] / rtf["pd"]
            results.append(
                result(
                    f"{robot}_{controller}_cost_ratio",
                    ratio,
                    "ratio",
                    f"real-time factor of a 20 s lap ({path_name}) with {controller}: "
                    f"{rtf[controller]:.2f} x over {rtf['pd']:.2f} x with "
                    f"{'the PD' if robot == 'octarm' else 'the TendonController'} alone",
                    ratio,
                )
            )
    return results


def bench_tendril() -> list[dict[str, Any]]:
    """The tendon-driven Tendril (3 sections x 4 segments; ``experiments.tendril``): static tips
    against MuJoCo's spatial tendons over 20 random tension sets, and the real-time factor of
    10 s under tension control, with and without its controller, over the bare plant."""
    from continuum_drake.experiments.tendril import (
        kmf_inspection,
        real_time_factors,
        statics_against_mujoco,
    )

    statics = statics_against_mujoco(sets=20, max_tension=1.0, seed=0)
    rates = real_time_factors(duration=10.0)
    inspection = kmf_inspection(count=4, seed=0)
    return [
        result(
            "tendon_statics_error_vs_mujoco",
            statics["largest"],
            "fraction",
            f"largest static tip difference over the robot's length, 20 tension sets uniform in "
            f"[0, 1] N (bends up to {statics['largest_bend_rad']:.2f} rad), against MuJoCo's "
            f"spatial tendons through sites; target <= 0.005",
        ),
        result(
            "tendril_rtf",
            rates["robot"],
            "x real time",
            "10 s of the Tendril under constant tensions (tension control, 4 ms steps), over the "
            "same PccPlant under the constant generalized force they give (ratio); target >= 20",
            rates["robot"] / rates["plant"],
        ),
        result(
            "tendril_slave_rtf",
            rates["slave"],
            "x real time",
            "the same with its TendonController (250 Hz) holding a commanded shape, over the bare "
            "plant (ratio)",
            rates["slave"] / rates["plant"],
        ),
        result(
            "tendril_kmf_inspection_error_mm",
            inspection["median_tip_error_mm"],
            "mm",
            f"KMF inspection (4.3.3), 4 reachable points: median settled tip error, "
            f"{inspection['reached']}/4 reached in {inspection['times'][-1]:.0f} s simulated "
            f"({inspection['explorations']} explorations); largest view offset "
            f"{100 * inspection['largest_view_offset']:.1f}% of the image width; targets <= 10 mm "
            f"and every view within 5%",
        ),
    ]


PAIRS = 9
"""Back-to-back pairs of runs a speed ratio is the median of (``bench_recording``)."""


def bench_recording() -> list[dict[str, Any]]:
    """Experiment 3 (0.1 s delay, 2 s) with a 100 Hz rosbag2 recording over without: the median
    ratio of ``PAIRS`` back-to-back pairs, in alternating order (the machine's speed wanders by
    up to 2x within seconds; a pair's two runs see nearly the same machine);
    and the live view's latency: a recorder serving the recorded teleoperation's topics,
    sampled at 100 Hz and each sample stamped with the wall clock when it is taken, through its
    writer process to a Foxglove client in another process (``tools.foxglove_probe``), 10 s."""
    import subprocess
    import tempfile

    from pydrake.systems.framework import DiagramBuilder

    from continuum_drake.data.recorder import RecordingConfig, RosRecorder
    from continuum_drake.experiments.teleoperation import experiment_config
    from continuum_drake.multibody import to_urdf
    from continuum_drake.teleop.recording import teleoperation_signals
    from continuum_drake.teleop.simulate import simulate_teleoperation

    rtf, ratios, shares = {"without": [], "with": []}, [], []
    with tempfile.TemporaryDirectory() as scratch:
        for k in range(PAIRS):
            pair = {}
            for name in ("without", "with") if k % 2 == 0 else ("with", "without"):
                config = experiment_config("unknown_obstacle", 0.1, duration=2.0)
                if name == "with":
                    bag = os.path.join(scratch, f"bag{k}")
                    config = replace(config, recording=RecordingConfig(bag, rate=100.0))
                run = simulate_teleoperation(config)
                pair[name] = run.real_time_factor
                rtf[name].append(run.real_time_factor)
                if run.recorder_statistics:
                    shares.append(run.recorder_statistics["busy_s"] / run.wall_time)
            ratios.append(pair["with"] / pair["without"])
        share = float(np.median(shares))
        # The live view: the topics a recorded teleoperation serves, with its sizes.
        config = experiment_config("unknown_obstacle", 0.1)
        from continuum_drake.teleop import AddTeleoperation

        builder = DiagramBuilder()
        loop = AddTeleoperation(builder, config)
        signals = teleoperation_signals(loop.ports, loop.slave.model)
        description = to_urdf(loop.slave.model, name="octarm")
        context = builder.Build().CreateDefaultContext()
        values = {
            port: loop.ports[port].Eval(loop.ports[port].get_system().GetMyContextFromRoot(context))
            for signal in signals
            for port in signal.ports
        }
        # Through the recorder's own path (its writer process builds, encodes and serves),
        # each sample timed by the wall clock: stamp = the publish's time.time_ns().
        live = RosRecorder(
            RecordingConfig(None, foxglove_port=0, stamp_origin="zero"), signals, description
        )
        out, probe = os.path.join(scratch, "probe.json"), None
        try:
            probe = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "continuum_drake.tools.foxglove_probe",
                    f"ws://127.0.0.1:{live.foxglove_port}",
                    "--seconds",
                    "12",
                    "--out",
                    out,
                ]
            )
            time.sleep(2.0)  # the client connects and subscribes
            end = time.monotonic() + 10.0
            next_tick = time.monotonic()
            while time.monotonic() < end:
                live.write_sample(time.time_ns() * 1e-9, values)
                next_tick += 0.01
                time.sleep(max(0.0, next_tick - time.monotonic()))
            probe.wait(timeout=60)
        finally:
            live.close()
            if probe is not None and probe.poll() is None:
                probe.kill()
        with open(out) as stream:
            received = json.load(stream)
    latencies = np.array(
        [now - log for times in received["times"].values() for log, now in times], dtype=float
    )
    if latencies.size == 0:
        raise RuntimeError("the Foxglove probe received no message")
    p50, p99 = np.percentile(latencies * 1e-6, [50, 99])
    ratio = float(np.median(ratios))
    rtf = {name: float(np.median(values)) for name, values in rtf.items()}
    return [
        result(
            "bag_write_overhead",
            ratio,
            "ratio",
            f"experiment 3 (0.1 s delay, 2 s) with a 100 Hz rosbag2 recording, its writer "
            f"process on the other core (median {rtf['with']:.2f} x real time) over without "
            f"({rtf['without']:.2f}): the median of {PAIRS} back-to-back pairs' ratios "
            f"(range {min(ratios):.2f}-{max(ratios):.2f}); target >= 0.9",
            ratio,
        ),
        result(
            "bag_recorder_share",
            share,
            "fraction",
            "the recorder's publishing time in the loop (reading its ports, sending them to the "
            f"writer process) over the recorded run's wall time (median of {PAIRS}; 1 - share is "
            "the ratio the loop's own cost gives)",
            1.0 - share,
        ),
        result(
            "foxglove_live_latency_ms_p99",
            p99,
            "ms",
            f"a recorder's sample to a Foxglove client in another process (through the writer "
            f"process), {len(signals)} topics at 100 Hz "
            f"for 10 s ({latencies.size} messages; p50 {p50:.2f} ms); target <= 20",
        ),
    ]


def bench_stability_map() -> list[dict[str, Any]]:
    """delay_stability_map grid points per second (linearise the 3-section loop + eigenvalues of
    its 480-tick monodromy), on a 3 x 3 grid of one-way delay x C_e."""
    from continuum_drake.analysis import analysis_config, delay_stability_map

    delays, gains = [0.0, 0.1, 0.2], [200.0, 450.0, 900.0]
    start = time.perf_counter()
    delay_stability_map(lambda d, g: analysis_config(d, C_e=g), delays, gains)
    elapsed = time.perf_counter() - start
    return [
        result(
            "stability_map_points_per_s",
            len(delays) * len(gains) / elapsed,
            "points/s",
            "3 x 3 grid, 0-0.2 s one-way delay, 158-230 states, 480-tick hyperperiod",
        )
    ]


def bench_kmf() -> list[dict[str, Any]]:
    """KmfMemory.predict with 10,000 primitives; the 3 DoF line's real-time factor."""
    from continuum_drake.experiments.kmf_tracking import run_kmf
    from continuum_drake.kmf import KmfMemory

    rng = np.random.default_rng(0)
    memory = KmfMemory(3)
    for _ in range(10000):
        memory.add(rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3), rng.normal(0, 0.01, 3))
    position, desired = np.zeros(3), np.array([0.01, 0.0, 0.0])
    memory.predict(position, desired)  # builds the KD-tree once
    t_predict = time_per_call(lambda: memory.predict(position, desired, 12))
    run = run_kmf("3dof")
    return [
        result(
            "kmf_predict_ms_10k",
            1e3 * t_predict,
            "ms/predict",
            "k = 12 nearest of 10,000; target <= 1",
        ),
        result(
            "kmf_rtf",
            run.summary["real_time_factor"],
            "sim s / wall s",
            f"3 DoF line ({run.summary['goals_reached']}/17 goals) with the rendered camera "
            "(RgbdSensor + VTK, 320 x 240 at 10 Hz); target >= 5",
        ),
    ]


def bench_search() -> list[dict[str, Any]]:
    """The whole planar study of 4.1.5 (building the problem with its 15 renders, then 150 runs
    x 1500 iterations), against the same runs learned one at a time."""
    from continuum_drake.experiments.search_studies import planar_study
    from continuum_drake.search import SearchProblem, actor_critic

    start = time.perf_counter()
    problem = SearchProblem.planar()
    built = time.perf_counter()
    planar_study(problem=problem)
    done = time.perf_counter()
    rng = np.random.default_rng(0)
    one_at_a_time = time.perf_counter()
    for s in problem.start_states():  # 15 of the 150 runs, one run per call
        actor_critic(problem, [s], 1500, 0.1, 0.3, 0.95, rng)
    sequential = (time.perf_counter() - one_at_a_time) * 10
    return [
        result(
            "search_planar_study_s",
            done - start,
            "s",
            f"ratio: the 150 runs learned one at a time (from 15) / all at once; rendering "
            f"{built - start:.2f} s; target <= 60",
            sequential / (done - built),
        )
    ]


def _mujoco_run(mj_model, tau, step_time, duration, log_times, h):
    """Experiment 4 on MuJoCo (``to_mjcf``) with RK4 at step ``h``: (q at ``log_times``, wall s)."""
    import mujoco

    mj_model.opt.timestep = h
    data = mujoco.MjData(mj_model)
    samples, k = [], 0
    start = time.perf_counter()
    steps = int(round(duration / h))
    for i in range(steps + 1):
        t = i * h
        while k < len(log_times) and log_times[k] <= t + 1e-12:
            samples.append(data.qpos.copy())
            k += 1
        if i == steps:
            break
        data.qfrc_applied[:] = tau if t >= step_time - 1e-12 else 0.0
        mujoco.mj_step(mj_model, data)
    return np.array(samples), time.perf_counter() - start


def _internal_plant_derivative_s(plant, states):
    """Seconds per call of ``PccPlant``'s internal MultibodyPlant: set [q, v], evaluate the
    time derivatives (C++ from Python; its applied forces as last set)."""
    internal, context = plant._plant, plant._plant.CreateDefaultContext()
    internal.get_applied_generalized_force_input_port().FixValue(
        context, np.zeros(internal.num_velocities())
    )
    cycle = itertools.cycle(states)

    def call():
        internal.SetPositionsAndVelocities(context, next(cycle))
        internal.EvalTimeDerivatives(context)

    return time_per_call(call)


def _empty_python_derivative_s(size):
    """Seconds per ``EvalTimeDerivatives`` of a Python LeafSystem with ``size`` continuous states
    whose ``DoCalcTimeDerivatives`` does nothing (state set before each call)."""
    from pydrake.systems.framework import LeafSystem

    class Empty(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            self.DeclareContinuousState(size)

        def DoCalcTimeDerivatives(self, context, derivatives):
            pass

    system = Empty()
    context = system.CreateDefaultContext()
    cycle = itertools.cycle([np.full(size, float(k)) for k in range(64)])

    def call():
        context.SetContinuousState(next(cycle))
        system.EvalTimeDerivatives(context)

    return time_per_call(call)


def bench_mujoco() -> list[dict[str, Any]]:
    """``PccPlant`` against MuJoCo on the same robot (``multibody.to_mjcf``), same process:
    one continuous-time derivative of experiment 4's 8-DoF plant against ``mj_forward``, and
    experiment 4 with the plant's default integrator against MuJoCo's RK4 at the largest step
    whose maximum error against a common fine reference is no larger than the plant's."""
    import mujoco
    from pydrake.systems.analysis import SimulatorConfig

    from continuum_drake.experiments.pcc_steps import (
        DEFAULT_DURATION,
        STEP_TIME,
        TABLE_3_2,
        experiment_model,
        run_experiment,
    )
    from continuum_drake.multibody import to_mjcf
    from continuum_drake.pcc import PccPlant
    from continuum_drake.pcc.compiled import CompiledPccDynamics

    experiment = TABLE_3_2[3]
    model = experiment_model(experiment)
    tau = np.zeros(model.nq)
    tau[model.v_index] = 1.0  # experiment 4: 1 N m on every v joint of both sections
    rng = np.random.default_rng(0)
    states = [
        np.concatenate([rng.uniform(-0.5, 0.5, model.nq), rng.normal(size=model.nq)])
        for _ in range(64)
    ]
    counter = iter(range(10**9))

    def plant_derivative(dynamics):
        plant = PccPlant(model, dynamics)
        context = plant.CreateDefaultContext()
        plant.GetInputPort("tau").FixValue(context, tau)
        plant.GetInputPort("external_forces").FixValue(context, np.zeros(model.nq))

        def derivative():
            context.SetContinuousState(states[next(counter) % len(states)])
            plant.EvalTimeDerivatives(context)

        return plant, derivative

    _, derivative = plant_derivative("compiled")
    multibody_plant, multibody_derivative = plant_derivative("multibody")
    kernel = CompiledPccDynamics(model)

    def kernel_call():
        kernel.derivatives(states[next(counter) % len(states)], tau)

    mj_model = mujoco.MjModel.from_xml_string(to_mjcf(model))
    mj_data = mujoco.MjData(mj_model)

    def forward():
        x = states[next(counter) % len(states)]
        mj_data.qpos[:], mj_data.qvel[:], mj_data.qfrc_applied[:] = (
            x[: model.nq],
            x[model.nq :],
            tau,
        )
        mujoco.mj_forward(mj_model, mj_data)

    timings = {"pcc": [], "multibody": [], "mujoco": [], "kernel": [], "empty": []}
    for _ in range(3):  # interleaved, best of three
        timings["pcc"].append(time_per_call(derivative))
        timings["multibody"].append(time_per_call(multibody_derivative))
        timings["mujoco"].append(time_per_call(forward))
        timings["kernel"].append(time_per_call(kernel_call))
        timings["empty"].append(_empty_python_derivative_s(2 * model.nq))
    us = {name: 1e6 * min(values) for name, values in timings.items()}
    pcc_us, mj_us, multibody_us = us["pcc"], us["mujoco"], us["multibody"]
    floor_us = us["kernel"] + us["empty"]
    multibody_floor_us = 1e6 * _internal_plant_derivative_s(multibody_plant, states) + us["empty"]

    reference = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.01
    )
    _, t_ref, x_ref, _ = run_experiment(experiment, simulator_config=reference)
    q_ref = x_ref[:, : model.nq]
    best = None
    for _ in range(3):
        _, _, x, stats = run_experiment(experiment)
        if best is None or stats["real_time_factor"] > best[1]["real_time_factor"]:
            best = (x, stats)
    pcc_error = np.abs(best[0][:, : model.nq] - q_ref).max()
    pcc_rtf = best[1]["real_time_factor"]
    matched = None
    for h in (1e-3, 0.8e-3, 0.625e-3, 0.5e-3, 0.4e-3, 0.25e-3):
        q, wall = _mujoco_run(mj_model, tau, STEP_TIME, DEFAULT_DURATION, t_ref, h)
        error = (
            np.abs(q - q_ref).max() if len(q) == len(q_ref) and np.all(np.isfinite(q)) else np.inf
        )
        if error <= pcc_error:
            wall = min(wall, _mujoco_run(mj_model, tau, STEP_TIME, DEFAULT_DURATION, t_ref, h)[1])
            matched = (h, error, DEFAULT_DURATION / wall)
            break
    results = [
        result(
            "pcc_derivative_us",
            pcc_us,
            "us",
            f"PccPlant (compiled, the default) EvalTimeDerivatives, 8 DoF, best of three "
            f"interleaved; ratio over MuJoCo mj_forward ({mj_us:.1f} us); over the MultibodyPlant "
            f"path ({multibody_us:.1f} us): {pcc_us / multibody_us:.2f}; target <= 10",
            pcc_us / mj_us,
        ),
        result(
            "pcc_derivative_multibody_us",
            multibody_us,
            "us",
            "PccPlant (dynamics='multibody', the previous default) EvalTimeDerivatives; ratio: "
            "the compiled one over it",
            pcc_us / multibody_us,
        ),
        result(
            "pcc_derivative_floor_us",
            floor_us,
            "us",
            f"what a Python PccPlant with the compiled kernel pays at least: the kernel called "
            f"from Python ({us['kernel']:.1f} us) plus a Python LeafSystem whose derivative "
            f"does nothing ({us['empty']:.1f} us); over MultibodyPlant the floor was "
            f"{multibody_floor_us:.1f} us; ratio: PccPlant's derivative over it",
            pcc_us / floor_us,
        ),
    ]
    if matched is not None:
        h, error, mj_rtf = matched
        results.append(
            result(
                "pcc_rtf_vs_mujoco_matched",
                pcc_rtf / mj_rtf,
                "ratio",
                f"experiment 4: PccPlant radau3 ({pcc_rtf:.0f} x real time, error {pcc_error:.1e} "
                f"rad) over MuJoCo RK4 at {1e3 * h:g} ms, mj_step from Python ({mj_rtf:.0f} x, "
                f"error {error:.1e} rad); target >= 1",
                pcc_rtf / mj_rtf,
            )
        )
    return results


def bench_sweep_executors(points: int = 16) -> list[dict[str, Any]]:
    """A 16-point ``delay_stability_map`` (4 delays x 4 gains) on two local worker processes
    against the same map in this process (bit-identical results checked)."""
    from continuum_drake.analysis import analysis_config, delay_stability_map
    from continuum_drake.executors import ProcessExecutor

    def config_for(delay, gain):
        return analysis_config(delay, C_e=gain)

    side = int(round(points**0.5))
    delays, gains = np.linspace(0.0, 0.15, side), np.geomspace(200.0, 900.0, side)
    start = time.perf_counter()
    serial = delay_stability_map(config_for, delays, gains)
    serial_time = time.perf_counter() - start
    with ProcessExecutor(2) as workers:
        start = time.perf_counter()
        delay_stability_map(
            config_for, delays[:1], gains[:2], executor=workers
        )  # start both workers
        startup = time.perf_counter() - start
        start = time.perf_counter()
        parallel = delay_stability_map(config_for, delays, gains, executor=workers)
        parallel_time = time.perf_counter() - start
    if not np.array_equal(serial[0], parallel[0]):
        raise RuntimeError("the two executors gave different maps")
    return [
        result(
            "sweep_speedup_2workers",
            serial_time / parallel_time,
            "ratio",
            f"{side * side}-point delay_stability_map, 2 local processes ({parallel_time:.1f} s, "
            f"after {startup:.1f} s of worker start-up) over in-process "
            f"({serial_time:.1f} s); target >= 1.7",
            serial_time / parallel_time,
        )
    ]


def bench_planning(pairs: int = 50) -> list[dict[str, Any]]:
    """RRTConnect on the 3-section OctArm (15 coordinates) in the planning study's cluttered
    scene over its 50 random start/goal pairs (joint space, no execution), and the collision
    checker's rate on random configurations."""
    from continuum_drake.experiments.planning_study import (
        PlanningStudy,
        cluttered_scene,
        planning_model,
        run_planning_study,
    )
    from continuum_drake.planning import CollisionScene, PlannerConfig, planning_bounds

    _, summary = run_planning_study(
        PlanningStudy(pairs=pairs, planners=["RRTConnect"], execute=False)
    )
    scene = CollisionScene(planning_model(), cluttered_scene())
    low, high = planning_bounds(scene.model, PlannerConfig())
    configurations = np.random.default_rng(0).uniform(low, high, (2000, low.size))
    start = time.perf_counter()
    for q in configurations:
        scene.is_free(q)
    rate = len(configurations) / (time.perf_counter() - start)
    s = summary["RRTConnect"]
    return [
        result(
            "planning_rrtconnect_median_ms",
            s["median_planning_time_ms"],
            "ms",
            f"{pairs} pairs, cluttered scene, joint space, success "
            f"{100 * s['success_rate']:.0f}%; target <= 500",
        ),
        result(
            "collision_checks_per_s",
            rate,
            "configurations/s",
            "SceneGraphCollisionChecker through CollisionScene.is_free, 7 obstacles, 6 segments",
        ),
    ]


def bench_rod_theory(pyelastica_elements: int = 40) -> list[dict[str, Any]]:
    """The PCC chain against rod theory (``experiments.rod_validation``): the midpoint chain's tip
    error against the exact elastica at 8 segments and its observed order between 8 and 16;
    experiment 4 with midpoint joints against the same run with the dissertation's base joints;
    and the PCC plant's real-time factor over PyElastica's on the soft rod's step end moment, at
    matched static tip accuracy against the exact arc (the fewest midpoint segments whose error is
    no larger than PyElastica's at ``pyelastica_elements`` elements, settled with its damper)."""
    from continuum_drake.experiments.pcc_steps import TABLE_3_2, run_experiment
    from continuum_drake.experiments.rod_validation import (
        LOAD_CASES,
        SLENDER_ROD,
        SOFT_ROD,
        cantilever_errors,
        end_moment_tip,
        observed_order,
        pcc_end_moment_error,
        simulate_pcc_step,
        simulate_pyelastica_step,
    )

    errors, _ = cantilever_errors(SLENDER_ROD, LOAD_CASES[0], "midpoint", [8, 16])
    order = observed_order([8, 16], errors)[0]

    def best_rtf(placement, repeats=3):
        return max(
            run_experiment(TABLE_3_2[3], joint_placement=placement)[3]["real_time_factor"]
            for _ in range(repeats)
        )

    base_rtf, midpoint_rtf = best_rtf("base"), best_rtf("midpoint")

    rod, moment, duration = SOFT_ROD, SOFT_ROD.EI / SOFT_ROD.length, 2.0
    _, settled, _, _ = simulate_pyelastica_step(rod, pyelastica_elements, moment, 4.0, damping=10.0)
    pyelastica_error = float(np.linalg.norm(settled[-1] - end_moment_tip(rod, moment))) / rod.length
    segments = next(
        n for n in range(1, 65) if pcc_end_moment_error(rod, n, moment) <= pyelastica_error
    )
    pcc_wall = min(simulate_pcc_step(rod, segments, moment, duration)[2] for _ in range(3))
    pyelastica_wall = min(
        simulate_pyelastica_step(rod, pyelastica_elements, moment, duration)[2] for _ in range(2)
    )
    pcc_rtf, pyelastica_rtf = duration / pcc_wall, duration / pyelastica_wall
    return [
        result(
            "pcc_midpoint_tip_error_8seg",
            errors[0],
            "fraction of L",
            "cantilever under its own weight (w L^3 / EI = 6), midpoint joints, 8 segments, "
            "against the exact elastica; target <= 0.01",
        ),
        result(
            "pcc_convergence_order",
            order,
            "order",
            "observed order of that error between 8 and 16 segments; target >= 1.8",
        ),
        result(
            "pcc_rtf_2section_midpoint",
            midpoint_rtf,
            "sim s / wall s",
            f"experiment 4 with midpoint joints; ratio over the base joints' run ({base_rtf:.1f} x "
            "real time) in the same process; target within 10%",
            midpoint_rtf / base_rtf,
        ),
        result(
            "pcc_vs_pyelastica_rtf",
            pcc_rtf / pyelastica_rtf,
            "ratio",
            f"soft rod, undamped step end moment, 2 s: PccPlant midpoint {segments} segments, RK3 "
            f"at 1/omega_max ({pcc_rtf:.1f} x real time) over PyElastica {pyelastica_elements} "
            f"elements, PositionVerlet ({pyelastica_rtf:.2f} x); static tip error against the arc "
            f"{pcc_end_moment_error(rod, segments, moment):.1e} and {pyelastica_error:.1e} of L",
            pcc_rtf / pyelastica_rtf,
        ),
    ]


def bench_model_mediated() -> list[dict[str, Any]]:
    """Model-mediated teleoperation in experiment 3 at its full length (``experiments.channels``):
    the obstacle direction error and the largest felt cable force during contact at 2 s one-way
    delay, and the felt contact stiffness over the wave channel's at 0.5 s."""
    from continuum_drake.experiments.channels import ChannelStudy, run_channel_case

    study = ChannelStudy()
    at_2s, run = run_channel_case(study, "model_mediated", 2.0, 0.0)
    mmt, _ = run_channel_case(study, "model_mediated", 0.5, 0.0)
    wave, _ = run_channel_case(study, "wave", 0.5, 0.0)
    ratio = mmt["felt_contact_stiffness_N_per_m"] / wave["felt_contact_stiffness_N_per_m"]
    return [
        result(
            "mmt_direction_error_deg_2s",
            at_2s["obstacle_direction_error_deg"],
            "deg",
            f"experiment 3, {study.duration:g} s, model-mediated, 2 s one-way delay "
            f"({run.real_time_factor:.1f} x real time); target <= 10",
        ),
        result(
            "mmt_contact_force_N_2s",
            at_2s["felt_contact_force_N"],
            "N",
            "largest felt cable force while the slave touches, same run; target >= 2",
        ),
        result(
            "mmt_felt_stiffness_ratio",
            ratio,
            "ratio",
            "felt contact stiffness at 0.5 s: model-mediated "
            f"{mmt['felt_contact_stiffness_N_per_m']:.3g} N/m over wave "
            f"{wave['felt_contact_stiffness_N_per_m']:.3g} N/m; target >= 20",
            ratio,
        ),
    ]


def bench_estimated_teleoperation() -> list[dict[str, Any]]:
    """Experiment 3 with ``sensing: estimated`` (``experiments.estimated_teleoperation``): the
    contact estimator's error over the true contact moment (direct channel, 0.1 s), and
    model-mediated teleoperation at 2 s one-way delay from the estimated contact, beside the
    same run on ground truth."""
    from continuum_drake.experiments.estimated_teleoperation import EstimatedTeleopStudy, run_study

    study = EstimatedTeleopStudy()
    rows = {(r["channel"], r["sensing"]): r for r in run_study(study)[0]}
    direct = rows[("direct", "estimated")]
    mmt, truth = rows[("model_mediated", "estimated")], rows[("model_mediated", "ground_truth")]
    return [
        result(
            "contact_estimate_error",
            direct["contact_estimate_error"],
            "fraction of peak",
            f"experiment 3, {study.duration:g} s, direct channel at 0.1 s: RMS error of the "
            "distal contact moment (momentum observer on the state estimate, from pressures, "
            "encoders and IMUs) during contact over the true moment's peak; target <= 0.15",
        ),
        result(
            "mmt_estimated_direction_error_deg_2s",
            mmt["obstacle_direction_error_deg"],
            "deg",
            f"experiment 3, model-mediated, 2 s one-way delay, sensing: estimated "
            f"({mmt['real_time_factor']:.2f} x real time); felt cable force in contact "
            f"{mmt['felt_contact_force_N']:.2f} N (target >= 2); ground truth "
            f"{truth['obstacle_direction_error_deg']:.2f} deg, {truth['felt_contact_force_N']:.2f}"
            " N; target <= 15",
        ),
        result(
            "mmt_estimated_felt_force_N_2s",
            mmt["felt_contact_force_N"],
            "N",
            "largest felt cable force while the slave touches, same run; target >= 2",
        ),
    ]


def _sleep_loop_late_fraction(duration, period=0.0004, late=0.002):
    """Fraction of ticks more than ``late`` s late of a bare Python loop that sleeps to a
    ``period`` schedule for ``duration`` s: what this machine allows any Python loop."""
    n = int(duration / period)
    lateness = np.zeros(n)
    start = time.perf_counter()
    for k in range(n):
        target = start + k * period
        remaining = target - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)
        lateness[k] = time.perf_counter() - target
    return float((lateness > late).mean())


def _steal_s():
    """{cpu: seconds} the hypervisor has taken from each CPU of this machine so far (Linux
    /proc/stat's steal column; {} elsewhere): time a virtual machine's program cannot run."""
    try:
        with open("/proc/stat") as stream:
            lines = [line.split() for line in stream if re.match(r"cpu\d+ ", line)]
    except OSError:
        return {}
    hz = os.sysconf("SC_CLK_TCK")
    return {int(f[0][3:]): int(f[8]) / hz for f in lines if len(f) > 8}


def _paced_tick_cpu_us(paced, seconds=2.0, rate=2500.0):
    """CPU time per tick [us] of a diagram whose one LeafSystem has a 2.5 kHz publish event
    doing 60 small numpy products, run for ``seconds`` unpaced or paced by Drake's (sleeping)
    ``Simulator.set_target_realtime_rate(1)``."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    matrix = np.random.default_rng(0).random((8, 8)) / 8.0

    class Work(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            self.DeclarePeriodicPublishEvent(1.0 / rate, 0.0, self._tick)

        def _tick(self, context):
            x = np.ones(8)
            for _ in range(60):
                x = matrix @ x

    builder = DiagramBuilder()
    builder.AddSystem(Work())
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0 if paced else 0.0)
    simulator.Initialize()
    start = time.process_time()
    simulator.AdvanceTo(seconds)
    return 1e6 * (time.process_time() - start) / (seconds * rate)


def bench_distributed(duration: float = 60.0) -> list[dict[str, Any]]:
    """Experiment 3 at 0.1 s emulated delay as two real-time processes over LCM on loopback
    (``continuum-drake slave`` and ``master``, started as separate Python processes, each on its
    own CPU, the master spinning): the master's 2.5 kHz tick lateness and the measured transport
    latency (both directions)."""
    import subprocess
    import tempfile

    baseline = _sleep_loop_late_fraction(20.0)
    unpaced, sleeping = _paced_tick_cpu_us(False), _paced_tick_cpu_us(True)
    port = 24000 + os.getpid() % 10000
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, CONTINUUM_DRAKE_KEY="the benchmark's shared key, 32 b")

        cpus = sorted(os.sched_getaffinity(0))

        def start(side, length):  # each on its own CPU where there are two
            pin = ["--cpu", str(cpus[-1] if side == "master" else cpus[0])] if len(cpus) > 1 else []
            if side == "master":
                pin += ["--pacing", "spin"]
            return subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "continuum_drake.tools.cli",
                    side,
                    "--lcm-url",
                    url,
                    "--session",
                    str(os.getpid()),
                    "--delay",
                    "0.1",
                    "--duration",
                    str(length),
                    "--summary",
                    os.path.join(tmp, f"{side}.json"),
                ]
                + pin,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )

        steal_before = _steal_s()
        slave, master = start("slave", duration + 1.0), start("master", duration)
        try:
            if master.wait(duration + 120) != 0 or slave.wait(60) != 0:
                raise RuntimeError("a distributed benchmark process failed")
        finally:
            for process in (master, slave):
                if process.poll() is None:
                    process.kill()
                    process.wait()
        steal_after = _steal_s()
        steal = {cpu: 1e3 * (steal_after[cpu] - before) for cpu, before in steal_before.items()}
        summaries = {}
        for side in ("master", "slave"):
            with open(os.path.join(tmp, f"{side}.json")) as stream:
                summaries[side] = json.load(stream)
        m, s = summaries["master"], summaries["slave"]
    transport = max(m["transport_latency_p99_ms"], s["transport_latency_p99_ms"])
    stolen = ", ".join(f"{ms:.0f} ms stolen from CPU {cpu}" for cpu, ms in steal.items()) or "n/a"
    return [
        result(
            "distributed_master_p99_lateness_ms",
            m["tick_lateness_p99_ms"],
            "ms",
            f"master 2.5 kHz ticks over {duration:g} s of experiment 3, slave beside it; "
            "target <= 1",
        ),
        result(
            "distributed_late_tick_fraction",
            m["late_tick_fraction"],
            "fraction",
            f"master ticks more than 2 ms late ({m['late_ticks']} of {m['ticks']}); a bare Python "
            f"loop sleeping to the same schedule alone: {baseline:.5f}; the spinning loop was "
            f"paused {m['spin_pauses']} times for over 1 ms (longest {m['spin_pause_max_ms']:.1f} "
            f"ms), the hypervisor reports {stolen}; target <= 0.001",
        ),
        result(
            "sleep_pacing_tick_cpu_us",
            sleeping,
            "us",
            "CPU per 2.5 kHz tick of a small numpy tick paced by Drake's sleeping simulator; ratio "
            f"over the same tick unpaced ({unpaced:.0f} us): why the benchmark spins the master "
            "(--pacing spin)",
            sleeping / unpaced,
        ),
        result(
            "distributed_transport_latency_p99_ms",
            transport,
            "ms",
            f"loopback, p99 of both directions (master {m['transport_latency_p99_ms']:.2f}, slave "
            f"{s['transport_latency_p99_ms']:.2f}; includes up to one polling period); target <= 2",
        ),
    ]


def serial_roundtrips(path: str, seconds: float) -> tuple[float, "LinkErrors"]:
    """Request-reply cycles per second of a ``DeviceClient`` with the HaptOct at ``path`` over
    ``seconds``: each HAPTOCT_COMMAND waits for the HAPTOCT_STATUS that echoes it."""
    from continuum_drake.hardware.client import DeviceClient
    from continuum_drake.hardware.protocol import HAPTOCT_COMMAND, HAPTOCT_STATUS

    client = DeviceClient(path, "haptoct", HAPTOCT_STATUS, stall_timeout=1.0)
    zeros = [0.0] * 9
    deadline = time.monotonic() + 10.0
    while not client.ready:
        client.poll(time.monotonic())
        if time.monotonic() > deadline:
            raise RuntimeError(f"the emulated HaptOct at {path} did not answer")
        time.sleep(0.001)
    cycles, start = 0, time.monotonic()
    while time.monotonic() - start < seconds:
        client.command(HAPTOCT_COMMAND, time.monotonic(), slave_error=zeros, cable_forces=zeros)
        sent = client._seq
        while True:
            statuses = client.poll(time.monotonic())
            if any(st["echo_seq"] == sent for st in statuses) or not client.ready:
                break
        cycles += 1
    elapsed = time.monotonic() - start
    errors = client.errors
    client.close()
    return cycles / elapsed, errors


def bench_serial(seconds: float = 5.0) -> list[dict[str, Any]]:
    """The HaptOct's serial protocol: request-reply cycles per second between the PC's client and
    ``continuum-drake emulate haptoct`` (a separate process, its 2.5 kHz firmware loop paced to
    the wall clock) over a pty with the protocol's real frame sizes; and the time to validate and
    decode one HAPTOCT_STATUS frame."""
    import subprocess

    from continuum_drake.hardware.framing import FrameDecoder, encode_frame, frame_size
    from continuum_drake.hardware.protocol import HAPTOCT_COMMAND, HAPTOCT_STATUS, decode

    emulator = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "continuum_drake.tools.cli",
            "emulate",
            "haptoct",
            "--duration",
            str(seconds + 30),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        path = emulator.stdout.readline().strip()
        rate, errors = serial_roundtrips(path, seconds)
    finally:
        emulator.terminate()
        emulator.wait(30)
    payload = HAPTOCT_STATUS.pack(
        device_time_us=1,
        counts=list(range(9)),
        limits=0,
        loop_rate_hz=2500,
        faults=0,
        echo_seq=7,
        forces=[0.5] * 9,
    )
    frame = encode_frame(HAPTOCT_STATUS.code, 42, payload)
    decoder = FrameDecoder()
    decode_s = time_per_call(lambda: decode(decoder.feed(frame)[0]))
    bytes_s = time_per_call(lambda: bytes(frame))
    return [
        result(
            "serial_roundtrip_hz",
            rate,
            "Hz",
            f"HaptOct request-reply cycles over a pty with the emulator ({len(frame)}-byte STATUS, "
            f"{frame_size(HAPTOCT_COMMAND.size)}-byte COMMAND frames; link errors "
            f"{errors.bad_crc + errors.bad_length + errors.lost_frames + errors.stalls}); ratio "
            "over the dissertation's 26 Hz link; target >= 500",
            rate / 26.0,
        ),
        result(
            "serial_frame_decode_us",
            1e6 * decode_s,
            "us",
            f"validate (CRC-16) and decode one {len(frame)}-byte HAPTOCT_STATUS; ratio over "
            "copying the frame's bytes in the same process",
            decode_s / bytes_s,
        ),
    ]


BENCHMARKS = [
    bench_kinematics,
    bench_pcc,
    bench_newton_euler,
    bench_estimator,
    bench_dynamic_estimator,
    bench_teleoperation,
    bench_contact,
    bench_recording,
    bench_stability_map,
    bench_kmf,
    bench_search,
    bench_distributed,
    bench_planning,
    bench_sweep_executors,
    bench_mujoco,
    bench_first_run,
    bench_rod_theory,
    bench_model_mediated,
    bench_estimated_teleoperation,
    bench_model_based_control,
    bench_control_cost,
    bench_tendril,
    bench_serial,
]


def format_table(report: dict[str, Any]) -> str:
    lines = [
        f"machine: {report['machine']}",
        f"{'name':<36} {'value':>12} {'unit':<12} {'ratio':>9}  reference",
    ]
    for r in report["results"]:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:9.3g}"
        lines.append(
            f"{r['name']:<36} {r['value']:12.4g} {r['unit']:<12} {ratio:>9}  {r['reference'] or ''}"
        )
    return "\n".join(lines)


def main(argv: Optional[list[str]] = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description="Run the continuum_drake benchmarks.")
    parser.add_argument("--out", default=os.path.join("out", "bench.json"))
    parser.add_argument("--only", nargs="*", help="names of benchmark functions to run")
    args = parser.parse_args(argv)

    selected = [b for b in BENCHMARKS if not args.only or b.__name__ in args.only]
    results = []
    for k, bench in enumerate(selected):
        print(f"[{k + 1}/{len(selected)}] {bench.__name__} ...", file=sys.stderr, flush=True)
        results.extend(bench())
    report = {"machine": machine_description(), "results": results}

    from continuum_drake.outputs import write_text_atomic

    write_text_atomic(args.out, json.dumps(report, indent=2) + "\n")
    print(format_table(report))
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
