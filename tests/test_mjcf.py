"""to_mjcf: MuJoCo (an engine nobody here wrote) computes the same accelerations as PccPlant for
1-3 sections and 1-4 segments per section, and as the SDF's MultibodyPlant for extensible ones."""

import mujoco
import numpy as np
import pytest

from continuum_drake.multibody import to_mjcf
from continuum_drake.params import OCTARM, OCTARM_CH3
from continuum_drake.pcc import PccModel, PccPlant
from continuum_drake.pcc.multibody_chain import make_multibody_diagram, multibody_projection


def mujoco_accelerations(model, q_mbp, v_mbp, tau_mbp):
    m = mujoco.MjModel.from_xml_string(to_mjcf(model))
    d = mujoco.MjData(m)
    assert m.nq == m.nv == q_mbp.size and 0 < m.opt.timestep <= 0.0005
    d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q_mbp, v_mbp, tau_mbp
    mujoco.mj_forward(m, d)
    return d.qacc.copy()


@pytest.mark.parametrize("placement", ["base", "midpoint"])
@pytest.mark.parametrize("sections", [1, 2, 3])
@pytest.mark.parametrize("segments", [1, 2, 3, 4])
def test_mujoco_accelerations_equal_pcc_plant(sections, segments, placement):
    model = PccModel(OCTARM[:sections], segments, joint_placement=placement)
    plant = PccPlant(model)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("external_forces").FixValue(context, np.zeros(model.nq))
    rng = np.random.default_rng(10 * sections + segments)
    for _ in range(3):
        q, qd, tau = (
            rng.uniform(-0.6, 0.6, model.nq),
            rng.normal(size=model.nq),
            rng.normal(size=model.nq),
        )
        plant.GetInputPort("tau").FixValue(context, tau)
        context.SetContinuousState(np.concatenate([q, qd]))
        qdd = plant.EvalTimeDerivatives(context).CopyToVector()[model.nq :]
        np.testing.assert_allclose(
            mujoco_accelerations(model, q, qd, tau),
            qdd,
            rtol=0,
            atol=1e-10 * max(1, np.abs(qdd).max()),
        )


@pytest.mark.parametrize("placement", ["base", "midpoint"])
@pytest.mark.parametrize("segments", [1, 2])
def test_extensible_mujoco_equals_the_sdf_multibody_plant(segments, placement):
    model = PccModel(OCTARM, segments, extensible=True, joint_placement=placement)
    diagram, plant = make_multibody_diagram(model)
    context = diagram.CreateDefaultContext()
    P, p0 = multibody_projection(model)
    rng = np.random.default_rng(segments)
    q = (
        P
        @ (
            model.default_q()
            + rng.uniform(-0.3, 0.3, model.nq)
            * np.where(np.isin(np.arange(model.nq), model.s_index), 0.05, 1)
        )
        + p0
    )
    v = rng.normal(size=plant.num_velocities())
    tau = rng.normal(size=plant.num_velocities())
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositionsAndVelocities(plant_context, np.concatenate([q, v]))
    diagram.GetInputPort("tau").FixValue(context, tau)
    vdot = diagram.EvalTimeDerivatives(context).CopyToVector()[plant.num_positions() :]
    np.testing.assert_allclose(
        mujoco_accelerations(model, q, v, tau),
        vdot,
        rtol=0,
        atol=1e-10 * max(1, np.abs(vdot).max()),
    )


def test_bad_arguments_are_named():
    model = PccModel(OCTARM[:1], 1)
    with pytest.raises(ValueError, match="timestep"):
        to_mjcf(model, timestep=0)
    with pytest.raises(ValueError, match="name"):
        to_mjcf(model, name="two words")


def _runs_stably(mj_model, seconds=0.5):
    """True if MuJoCo integrates ``seconds`` from a bent start without an instability warning
    (MuJoCo resets a diverged state and warns: the warning counts)."""
    data = mujoco.MjData(mj_model)
    data.qpos[:] = np.where(mj_model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE, 0.3, 0.0)
    for _ in range(int(round(seconds / mj_model.opt.timestep))):
        mujoco.mj_step(mj_model, data)
    bad = (
        mujoco.mjtWarning.mjWARN_BADQACC,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQPOS,
    )
    return all(data.warning[w].number == 0 for w in bad) and np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("segments", [2, 3, 4])
@pytest.mark.parametrize("placement", ["base", "midpoint"])
@pytest.mark.parametrize("extensible", [False, True])
def test_every_model_runs_stably_at_the_default_step(
    segments, placement, extensible, tmp_path, monkeypatch
):
    """The default step (``stable_timestep``) keeps RK4 stable for every chain to_mjcf writes;
    the dissertation's fixed 0.5 ms diverges from 3 segments per section."""
    from continuum_drake.multibody import stable_timestep

    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT here

    sections = OCTARM if extensible else OCTARM_CH3
    model = PccModel(sections, segments, extensible=extensible, joint_placement=placement)
    written = mujoco.MjModel.from_xml_string(to_mjcf(model))
    assert written.opt.timestep == pytest.approx(stable_timestep(model))
    assert written.opt.timestep <= 0.0005
    assert _runs_stably(written)
    if segments >= 3:
        assert not _runs_stably(mujoco.MjModel.from_xml_string(to_mjcf(model, timestep=0.0005)))
