"""The sensor models, the dynamic state estimator and the contact observer of
``continuum_drake.sensing``, each against an independent reference: the configured statistics,
second differences of the chain's positions, the simulated plant's true state, and a known
applied external force."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.sensing import (
    KalmanConfig,
    MomentumObserver,
    SampledSensor,
    SensorConfig,
    SensorKinematics,
    SensorSuiteConfig,
    imu_placements,
)

MODEL = PccModel(OCTARM)


def _run_sensor(config, value, duration, seed=0, stream=0):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(value))
    sensor = builder.AddSystem(SampledSensor(len(value), config, seed, stream))
    builder.Connect(source.get_output_port(0), sensor.GetInputPort("ideal"))
    log = LogVectorOutput(sensor.GetOutputPort("measurement"), builder, 1.0 / config.rate)
    count = LogVectorOutput(sensor.GetOutputPort("sequence"), builder, 1.0 / config.rate)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return log.FindLog(context).data().T, count.FindLog(context).data().T[:, 0]


def test_a_sampled_sensor_has_its_latency_bias_noise_and_quantisation():
    value = np.array([0.3, -1.2, 2.0])
    config = SensorConfig(
        enabled=True, rate=100.0, latency=0.025, noise=0.01, bias=0.05, quantization=0.001
    )
    readings, sequence = _run_sensor(config, value, 20.0)
    assert config.latency_samples == 3
    # Logged at t = k / rate, before that update: the reading taken at t_(k-3) is delivered.
    np.testing.assert_array_equal(sequence[:7], [0, 0, 0, 1, 2, 3, 4])
    np.testing.assert_array_equal(readings[:3], 0.0)  # nothing delivered yet
    delivered = readings[3:]
    np.testing.assert_allclose(delivered / 0.001, np.round(delivered / 0.001), atol=1e-6)
    assert delivered.mean(axis=0) == pytest.approx(value + 0.05, abs=0.002)
    assert delivered.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)
    again, _ = _run_sensor(config, value, 20.0)
    np.testing.assert_array_equal(again, readings)  # seeded: the same noise
    other, _ = _run_sensor(config, value, 20.0, stream=1)
    assert np.abs(other - readings).max() > 0.005  # another stream, other noise


def test_a_sensor_without_latency_is_read_at_its_own_sample_time():
    """Latency 0: a reading taken at a sample time is what an update at that time reads (the
    tick samples, then computes), and it is held until the next sample."""
    builder = DiagramBuilder()
    ideal = builder.AddSystem(Sine([1.0], [1.0], [0.0]))
    sensor = builder.AddSystem(SampledSensor(1, SensorConfig(enabled=True, rate=100.0)))
    builder.Connect(ideal.get_output_port(0), sensor.GetInputPort("ideal"))
    on_ticks = LogVectorOutput(sensor.GetOutputPort("measurement"), builder, 0.01)
    between = LogVectorOutput(sensor.GetOutputPort("measurement"), builder, 0.015)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    context = simulator.get_context()
    log = on_ticks.FindLog(context)
    np.testing.assert_allclose(log.data()[0], np.sin(log.sample_times()), atol=1e-12)
    log = between.FindLog(context)
    held = np.floor(log.sample_times() / 0.01 + 1e-9) * 0.01
    np.testing.assert_allclose(log.data()[0], np.sin(held), atol=1e-12)


def test_sensor_settings_are_checked_by_name():
    for field, value in (("rate", 0.0), ("latency", -1.0), ("noise", -0.1), ("bias", np.nan)):
        with pytest.raises(ValueError, match=field):
            SensorConfig(**{field: value})
    with pytest.raises(ValueError, match="latency"):
        SensorConfig(rate=1000.0, latency=2.0)


@pytest.mark.parametrize("segments, placement", [(2, "base"), (3, "base"), (2, "midpoint")])
def test_imus_sit_at_each_sections_midpoint_and_end(segments, placement):
    model = PccModel(OCTARM, segments, joint_placement=placement)
    kin = SensorKinematics(model)
    scratch = kin.scratch()
    q = model.rest_q  # straight: positions along the backbone's z
    kin._set(scratch, q, np.zeros_like(q))
    z = [
        (kin.plant.EvalBodyPoseInWorld(scratch.context, b) @ p)[2]
        for b, p in zip(kin.bodies, kin.points)
    ]
    ends = np.cumsum([s.length for s in OCTARM])
    starts = ends - [s.length for s in OCTARM]
    expected = np.ravel([[a + (b - a) / 2, b] for a, b in zip(starts, ends)])
    np.testing.assert_allclose(z, expected, atol=1e-12)
    assert [p.name for p in imu_placements(model)][:2] == ["s0_mid", "s0_end"]


def test_imu_readings_equal_second_differences_of_their_points():
    """Gyros against the rotation's difference, accelerometers against a second difference of
    the IMU points along q(t) = q + qd t + qdd t^2 / 2 (Drake's algebra against plain
    geometry)."""
    kin = SensorKinematics(MODEL)
    scratch = kin.scratch()
    rng = np.random.default_rng(4)
    q, qd, qdd = rng.normal(0, 0.3, MODEL.nq), rng.normal(0, 0.5, MODEL.nq), rng.normal(size=12)
    h = 1e-5

    def points(x):
        kin._set(scratch, x, np.zeros_like(x))
        return [
            kin.plant.EvalBodyPoseInWorld(scratch.context, b) @ p
            for b, p in zip(kin.bodies, kin.points)
        ]

    forward, here, back = (
        points(q + qd * h + qdd * h * h / 2),
        points(q),
        points(q - qd * h + qdd * h * h / 2),
    )
    rotations = kin.rotations(scratch, q)
    expected = np.concatenate(
        [
            R.T @ ((f - 2 * c + b) / h**2 - MODEL.gravity)
            for R, f, c, b in zip(rotations, forward, here, back)
        ]
    )
    np.testing.assert_allclose(kin.specific_forces(scratch, q, qd, qdd), expected, atol=1e-4)
    after = kin.rotations(scratch, q + qd * h)
    before = kin.rotations(scratch, q - qd * h)
    gyros = []
    for R, Ra, Rb in zip(rotations, after, before):
        W = R.T @ (Ra - Rb) / (2 * h)  # [w]x in the body frame
        gyros.append([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(kin.gyros(scratch, q, qd), np.ravel(gyros), atol=1e-6)
    np.testing.assert_allclose(
        kin.jacobians(scratch, q, qd).gyro @ qd, kin.gyros(scratch, q, qd), atol=1e-12
    )


@pytest.mark.parametrize(
    "model",
    [
        PccModel(OCTARM, 3),
        PccModel(OCTARM, 2, joint_placement="midpoint"),
        PccModel(OCTARM, 2, extensible=True),
    ],
    ids=["3_segments", "midpoint", "extensible"],
)
def test_the_chain_jacobians_agree_with_each_bodys_own_readings(model):
    """``jacobians`` reads every point through the last segment's Jacobian, masked to each
    segment's joints; the sensor models read each body's own velocity and acceleration."""
    kin = SensorKinematics(model)
    scratch = kin.scratch()
    rng = np.random.default_rng(3)
    q = model.rest_q + rng.normal(0, 0.2, model.nq)
    qd, qdd = rng.normal(0, 0.5, model.nq), rng.normal(0, 0.5, model.nq)
    jac = kin.jacobians(scratch, q, qd)
    np.testing.assert_allclose(jac.gyro @ qd, kin.gyros(scratch, q, qd), atol=1e-12)
    np.testing.assert_allclose(
        jac.static_specific_forces + jac.velocity_specific_forces + jac.point @ qdd,
        kin.specific_forces(scratch, q, qd, qdd),
        atol=1e-10,
    )
    np.testing.assert_allclose(jac.tip, model.tip_position(q), atol=1e-12)
    step = 1e-6
    columns = [
        (model.tip_position(q + step * e) - model.tip_position(q - step * e)) / (2 * step)
        for e in np.eye(model.nq)
    ]
    np.testing.assert_allclose(jac.tip_jacobian, np.array(columns).T, atol=1e-7)


def test_the_plants_generalized_acceleration_is_the_models_forward_dynamics():
    plant = PccPlant(MODEL)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    q, qd, tau = rng.normal(0, 0.3, 12), rng.normal(0, 0.5, 12), rng.normal(size=12)
    context.SetContinuousState(np.concatenate([q, qd]))
    plant.GetInputPort("tau").FixValue(context, tau)
    np.testing.assert_allclose(
        plant.GetOutputPort("generalized_acceleration").Eval(context),
        MODEL.forward_dynamics(q, qd, tau),
        rtol=1e-9,
        atol=1e-9,
    )


def test_the_kalman_filter_tracks_experiment_7_with_its_model_and_with_wrong_ones():
    """Experiment 7 of Table 3.2 (q moving by 0.5 rad RMS), estimated from noisy sensors with
    the plant's model and with stiffness and mass off by +-20 %, against the plant's true state
    and against the static estimator of 3.3 with the same model on the same encoders."""
    from continuum_drake.experiments.estimation_tracking import EstimationStudy, run_study

    study = EstimationStudy(experiments=[7], duration=2.0, smoother_experiments=[])
    summary, _ = run_study(study, progress=None)
    runs = summary["exp7"]
    right = runs["plant_model"]
    assert right["rms_q_rad"] > 0.3
    assert right["rms_orientation_error_rad"] < 8e-3, right  # 4.3 mrad measured (quick run)
    assert max(right["normalised_q_error"]) < 3.0, right  # the covariance is about right
    for name in ("stiffer_lighter", "softer_heavier"):
        wrong = runs[name]
        assert wrong["rms_orientation_error_rad"] < 1e-2, (name, wrong)  # 4.9, 5.2 mrad
        assert wrong["static_over_dynamic"] > 2.0, (name, wrong)  # 3.3, 6.4 measured


def test_the_kalman_filter_needs_a_channel_and_names_its_settings():
    off = SensorSuiteConfig(
        **{name: SensorConfig(enabled=False) for name in SensorSuiteConfig.CHANNELS}
    )
    from continuum_drake.sensing import PccKalmanFilter

    with pytest.raises(ValueError, match="sensors must enable"):
        PccKalmanFilter(MODEL, off)
    with pytest.raises(ValueError, match="process_noise"):
        KalmanConfig(process_noise=0.0)


def test_the_momentum_observer_recovers_a_known_external_force():
    """A constant external generalized force on two distal joints while the arm swings: the
    observer, on the plant's state and its torques, finds it within 5% after 1 s (20 time
    constants) and sees nothing on the other joints."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PccPlant(MODEL, time_step=0.002))
    torque = builder.AddSystem(
        Sine(np.tile([3.0, 1.0], MODEL.nq // 2), np.full(MODEL.nq, 2.0), np.zeros(MODEL.nq))
    )
    builder.Connect(torque.get_output_port(0), plant.GetInputPort("tau"))
    external = np.zeros(MODEL.nq)
    external[8], external[11] = 0.8, -0.5
    source = builder.AddSystem(ConstantVectorSource(external))
    builder.Connect(source.get_output_port(0), plant.GetInputPort("external_forces"))
    observer = builder.AddSystem(MomentumObserver(MODEL))
    builder.Connect(plant.GetOutputPort("state"), observer.GetInputPort("state"))
    builder.Connect(torque.get_output_port(0), observer.GetInputPort("tau"))
    log = LogVectorOutput(observer.GetOutputPort("external_force"), builder, 0.01)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.0)
    found = log.FindLog(simulator.get_context()).data().T[100:]
    assert np.abs(found - external).max() < 0.05 * 0.8


def test_the_filters_measurement_jacobians_equal_finite_differences():
    """Each channel's Jacobian against central differences of its own reading function: the
    encoders and the marker in q, the gyros in qd, the accelerometers in q and qd, through
    gravity and the model's acceleration. The filter neglects the terms that vanish with qd and
    qdd (Coriolis, and the Jacobians' and M's own change times qdd), so the arm is held still
    by its torques here."""
    from continuum_drake.sensing import PccKalmanFilter

    suite = replace(SensorSuiteConfig(), marker=SensorConfig(enabled=True))
    kalman = PccKalmanFilter(MODEL, suite)
    scratch = kalman.kinematics.scratch()
    rng = np.random.default_rng(7)
    q = rng.normal(0, 0.3, MODEL.nq)
    tau = MODEL.elastic_forces(q) + MODEL.gravity_forces(q)  # holds q: qdd = 0
    x = np.concatenate([q, np.zeros(2 * MODEL.nq)])  # [q; qd; f]

    def reading(channel, x):
        return kalman.measure(channel, kalman.linearise(scratch, x, tau))

    # The filter predicts the readings its own way (Jacobians and bias accelerations); the
    # sensor models compute them from the chain's accelerations: the two agree while moving.
    moving = np.concatenate([q, rng.normal(0, 0.5, MODEL.nq), rng.normal(0, 0.5, MODEL.nq)])
    lin = kalman.linearise(scratch, moving, tau)
    kin = kalman.kinematics
    q_m, qd_m = moving[: MODEL.nq], moving[MODEL.nq : 2 * MODEL.nq]
    np.testing.assert_allclose(
        kalman.measure("accelerometers", lin)[0],
        kin.specific_forces(scratch, q_m, qd_m, lin.qdd),
        atol=1e-9,
    )
    np.testing.assert_allclose(
        kalman.measure("gyros", lin)[0], kin.gyros(scratch, q_m, qd_m), atol=1e-12
    )
    for channel in ("encoders", "gyros", "accelerometers", "marker"):
        _, H = reading(channel, x)
        step, columns = 1e-6, []
        for i in range(x.size):
            dx = np.zeros(x.size)
            dx[i] = step
            columns.append((reading(channel, x + dx)[0] - reading(channel, x - dx)[0]) / (2 * step))
        np.testing.assert_allclose(H, np.array(columns).T, atol=2e-3 * max(1.0, np.abs(H).max()))


def test_the_observer_gain_must_be_one_its_update_can_follow():
    from continuum_drake.sensing import ContactObserverConfig

    with pytest.raises(ValueError, match="gain"):
        ContactObserverConfig(gain=1000.0, rate=250.0)
