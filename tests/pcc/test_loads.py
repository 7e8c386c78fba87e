"""TipForce: J_tip^T F from the start time on."""

import numpy as np
import pytest

from continuum_drake.params import OCTARM
from continuum_drake.pcc import PccModel
from continuum_drake.pcc.loads import TipForce, tip_jacobian


@pytest.mark.parametrize("extensible", [False, True])
@pytest.mark.parametrize("placement", ["base", "midpoint"])
def test_tip_jacobian_is_the_tip_positions_derivative(extensible, placement):
    model = PccModel(OCTARM, 3, extensible=extensible, joint_placement=placement)
    q = model.rest_q + np.random.default_rng(1).normal(size=model.nq) * 0.2
    h = 1e-6
    numeric = np.array(
        [
            (model.tip_position(q + h * e) - model.tip_position(q - h * e)) / (2 * h)
            for e in np.eye(model.nq)
        ]
    ).T
    np.testing.assert_allclose(tip_jacobian(model, q), numeric, atol=1e-8)


def test_tip_force_starts_on_time_and_converts_to_autodiff():
    model = PccModel(OCTARM[:2], 2)
    force = (0.0, 2.0, -1.0)
    system = TipForce(model, force, start_time=1.0)
    context = system.CreateDefaultContext()
    x = np.concatenate([model.rest_q + 0.1, np.zeros(model.nq)])
    system.GetInputPort("state").FixValue(context, x)
    assert not system.GetOutputPort("generalized_force").Eval(context).any()
    context.SetTime(1.0)
    expected = tip_jacobian(model, x[: model.nq]).T @ np.array(force)
    np.testing.assert_allclose(system.GetOutputPort("generalized_force").Eval(context), expected)
    assert system.ToAutoDiffXd() is not None
    with pytest.raises(ValueError, match="force"):
        TipForce(model, (1.0, 2.0))
