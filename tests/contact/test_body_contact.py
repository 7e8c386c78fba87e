"""BodyContact: contact along the whole body through Drake's signed-distance queries."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from continuum_drake.contact import (
    SCENES,
    AddBodyContact,
    BodyContact,
    ContactParams,
    ContactScene,
    ObstacleConfig,
)
from continuum_drake.errors import SimulationError
from continuum_drake.pcc import PccPlant
from continuum_drake.simulation import run_diagram
from continuum_drake.tendons import TendrilConfig

MODEL = TendrilConfig().model()  # 3 sections x 4 segments of 0.1 m, radius 8 mm, no gravity
FRICTIONLESS = ContactParams(dissipation=0.0, self_friction=0.0)


def _evaluate(system, q, qd=None):
    context = system.CreateDefaultContext()
    qd = np.zeros_like(q) if qd is None else qd
    system.GetInputPort("state").FixValue(context, np.concatenate([q, qd]))
    return system, context


def test_a_sphere_on_the_tip_pushes_by_its_closed_form_penetration():
    """A sphere of radius R centred on the straight robot's axis at z = L + r + R - d touches
    the tip's rounded end only: one contact of penetration d at the axis, force k d along -z,
    and no generalized force on an inextensible robot's bending joints."""
    L, r, R, d = 1.2, float(MODEL.segment_radius[-1]), 0.05, 0.002
    sphere = ObstacleConfig("ball", "sphere", [R], position=[0.0, 0.0, L + r + R - d])
    system, context = _evaluate(
        BodyContact(MODEL, ContactScene([sphere], FRICTIONLESS)), MODEL.rest_q
    )
    (contact,) = system.contacts(context)
    assert contact.body == "seg11" and contact.other == "ball"
    assert contact.penetration == pytest.approx(d, rel=1e-6)
    np.testing.assert_allclose(contact.point, [0.0, 0.0, L + r - d / 2], atol=1e-9)
    np.testing.assert_allclose(contact.force, [0.0, 0.0, -FRICTIONLESS.stiffness * d], atol=1e-6)
    tau = system.GetOutputPort("generalized_force").Eval(context)
    np.testing.assert_allclose(tau, 0.0, atol=1e-9)
    assert system.GetOutputPort("contact_count").Eval(context)[0] == 1.0
    assert system.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(4.0, rel=1e-6)


def test_the_generalized_force_is_minus_the_gradient_of_the_penalty_energy():
    """Frictionless and undamped, the force is k d along the normal, so the generalized force
    must be -dV/dq of V = k/2 sum d^2 (central differences of the query's penetrations): a
    check of the Jacobians, the contact points and the normals at once."""
    box = ObstacleConfig("box", "box", [0.1, 0.1, 0.1], position=[0.054, 0.0, 0.15])
    system = BodyContact(MODEL, ContactScene([box], FRICTIONLESS))
    q = MODEL.constant_curvature(np.array([0.1, 0.05, -0.1, 0.2, 0.0, 0.1]))
    _, context = _evaluate(system, q)

    def energy(q):
        system.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
        return (
            0.5 * FRICTIONLESS.stiffness * sum(c.penetration**2 for c in system.contacts(context))
        )

    system.GetInputPort("state").FixValue(context, np.concatenate([q, 0 * q]))
    tau = system.GetOutputPort("generalized_force").Eval(context).copy()
    assert len(system.contacts(context)) >= 2 and np.abs(tau).max() > 1.0
    gradient = np.array([(energy(q + e) - energy(q - e)) / 2e-6 for e in 1e-6 * np.eye(MODEL.nq)])
    np.testing.assert_allclose(tau, -gradient, atol=1e-4 * np.abs(tau).max())


def test_friction_opposes_sliding_and_every_force_is_bounded():
    """Sliding along a wall the friction force opposes the sliding at mu f_n (regularised); a
    deep penetration's force is held at max_force."""
    params = ContactParams(dissipation=0.0, max_force=5.0)
    wall = ObstacleConfig("wall", "box", [0.1, 0.4, 1.4], position=[0.054, 0.0, 0.7], friction=0.4)
    system = BodyContact(MODEL, ContactScene([wall], params))
    qd = np.zeros(MODEL.nq)
    qd[MODEL.v_index[0]] = 1.0  # bending about y at the base: every point moves along x ...
    qd[MODEL.u_index[0]] = -1.0  # ... and about x: along +y, sliding on the wall
    _, context = _evaluate(system, MODEL.rest_q, qd)
    contacts = system.contacts(context)
    assert contacts and all(np.linalg.norm(c.force) <= 5.0 + 1e-9 for c in contacts)
    deep = BodyContact(
        MODEL,
        ContactScene(
            [ObstacleConfig("deep", "box", [0.1, 0.1, 0.1], position=[0.03, 0.0, 0.5])], params
        ),
    )
    _, deep_context = _evaluate(deep, MODEL.rest_q)
    assert max(np.linalg.norm(c.force) for c in deep.contacts(deep_context)) == pytest.approx(5.0)
    small = BodyContact(MODEL, ContactScene([wall], ContactParams(dissipation=0.0)))
    _, context = _evaluate(small, MODEL.rest_q, 0.01 * qd)
    for c in small.contacts(context):
        tangent = c.force - (c.force @ c.normal) * c.normal
        normal = c.force @ c.normal
        assert np.linalg.norm(tangent) <= 0.4 * normal + 1e-9
        assert tangent[1] < 0.0  # the points slide along +y: friction pushes along -y


def test_self_contact_between_far_segments_and_never_between_neighbours():
    """The Tendril curled back on itself: its distal segments meet its proximal ones (a self
    contact); straight, no pair of links touches (neighbours overlap at every joint and are
    filtered)."""
    straight = BodyContact(MODEL, ContactScene([], ContactParams()))
    _, context = _evaluate(straight, MODEL.rest_q)
    assert straight.contacts(context) == []
    q = MODEL.constant_curvature(np.array([0.0, 3.3, 0.0, 3.3, 0.0, 0.0]))
    _, context = _evaluate(straight, q)
    touching = straight.contacts(context)
    assert touching and all(
        c.body.startswith("seg") and c.other.startswith("seg") for c in touching
    )
    apart = BodyContact(MODEL, ContactScene([], ContactParams(self_contact=False)))
    _, context = _evaluate(apart, q)
    assert apart.contacts(context) == []


def test_a_robot_pushed_into_a_wall_settles_in_static_balance():
    """The plant with BodyContact on its external forces, a constant base torque pressing it
    into a wall: at a 2 ms step it settles in 10 s (velocities under 1e-3), every force within
    max_force, and the final state balances springs, torque and contact (static residual)."""
    wall = ObstacleConfig("wall", "box", [0.1, 0.4, 1.4], position=[0.1, 0.0, 0.7])
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("tendril", PccPlant(MODEL, time_step=0.002))
    contact = AddBodyContact(builder, plant, ContactScene([wall]))
    torque = np.zeros(MODEL.nq)
    torque[MODEL.v_index[0]] = 0.05  # [N m] about y at the base: tips the robot towards +x
    source = builder.AddSystem(ConstantVectorSource(torque))
    builder.Connect(source.get_output_port(), plant.GetInputPort("tau"))
    builder.Connect(
        contact.GetOutputPort("generalized_force"), plant.GetInputPort("external_forces")
    )
    run = run_diagram(builder.Build(), 10.0)
    root = run.simulator.get_context()
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(root))
    c = contact.GetMyContextFromRoot(root)
    contacts = contact.contacts(c)
    assert contacts and all(np.linalg.norm(k.force) <= ContactParams().max_force for k in contacts)
    assert np.abs(x[MODEL.nq :]).max() < 1e-3
    tau_contact = contact.GetOutputPort("generalized_force").Eval(c)
    residual = MODEL.static_residual(x[: MODEL.nq], torque + tau_contact)
    assert np.abs(residual).max() < 1e-2 * np.abs(torque).max()  # within 1 % of the push


def test_the_named_scenes_build_and_bad_scenes_are_named():
    for name, make in SCENES.items():
        BodyContact(MODEL, make())
    with pytest.raises(ValueError, match="size"):
        ObstacleConfig("b", "sphere", [0.1, 0.2])
    with pytest.raises(ValueError, match="shape"):
        ObstacleConfig("b", "cone")
    with pytest.raises(ValueError, match="used twice"):
        ContactScene([ObstacleConfig("a"), ObstacleConfig("a")])
    with pytest.raises(ValueError, match="mesh"):
        ObstacleConfig("m", "mesh", [1.0])
    system = BodyContact(MODEL, SCENES["plane"]())
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, np.full(2 * MODEL.nq, np.nan))
    with pytest.raises(SimulationError, match="state"):
        system.GetOutputPort("generalized_force").Eval(context)
