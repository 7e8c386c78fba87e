"""A closed form for one section pressed against a plane: a single OctArm section (4 segments,
inextensible, no gravity) bent by a torque on every v joint leans its tip's rounded end on a
frictionless wall. Linearised in the joint angles, each joint balances k_j theta_j = tau -
F a_j (a_j the tip's height over joint j, the contact's lever) and the tip moves
x = sum_j theta_j a_j, so with the wall at x_w and the contact's stiffness k_c:

    F = k_c (tau A + r - x_w) / (1 + k_c B),  x = tau A - F B,
    A = sum_j a_j / k_j,  B = sum_j a_j^2 / k_j.

BodyContact and the static solver (no linearisation) must give the same tip force and
deflection to the second order of the angles."""

import numpy as np
import pytest

from continuum_drake.contact import BodyContact, ContactParams, ContactScene, ObstacleConfig
from continuum_drake.contact.statics import static_contact_equilibrium
from continuum_drake.params import NO_GRAVITY, OCTARM
from continuum_drake.pcc import PccModel


@pytest.mark.parametrize("torque", [0.15, 0.3])
def test_a_section_against_a_wall_matches_the_closed_form(torque):
    model = PccModel(OCTARM[:1], 4, extensible=False, gravity=NO_GRAVITY)
    r = float(model.segment_radius[-1])
    wall = r + 0.004  # the wall's face 4 mm beyond the straight section's surface
    k_c = 5000.0
    box = ObstacleConfig(
        "wall", "box", [0.1, 0.4, 0.4], position=[wall + 0.05, 0.0, 0.15], friction=0.0
    )
    scene = ContactScene([box], ContactParams(stiffness=k_c))
    contact = BodyContact(model, scene)
    tau = np.zeros(model.nq)
    tau[model.v_index] = torque
    q, residual = static_contact_equilibrium(contact, tau)
    context = contact.CreateDefaultContext()
    contact.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
    (touch,) = contact.contacts(context)  # the tip's rounded end alone
    assert touch.body == f"seg{model.num_segments - 1}"

    joints = model.joint_positions(model.rest_q)[:, 2]
    length = model.backbone_points(model.rest_q)[-1, 2]
    a = length - joints
    k = model.stiffness[model.v_index]
    A, B = np.sum(a / k), np.sum(a**2 / k)
    F = k_c * (torque * A + r - wall) / (1 + k_c * B)
    x = torque * A - F * B
    assert F > 0.0  # the free tip would pass the wall
    theta = np.abs(q[model.v_index]).max()
    assert np.linalg.norm(touch.force) == pytest.approx(F, rel=3 * theta**2 + 1e-3)
    tip = model.backbone_points(q)[-1]
    assert tip[0] == pytest.approx(x, rel=3 * theta**2 + 1e-3)
    assert residual < 1e-6
