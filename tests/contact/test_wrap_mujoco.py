"""The static wrap: the OctArm (3 x 4) at rest round a frictionless cylinder, BodyContact's
quasi-static equilibrium against MuJoCo's twin settled from straight (an independent engine)."""

import numpy as np
import pytest

from continuum_drake.contact import BodyContact, ContactScene, ObstacleConfig
from continuum_drake.contact.statics import static_contact_equilibrium
from continuum_drake.experiments.contact import octarm_wrap_model, wrap_equilibrium_vs_mujoco


def test_the_static_wrap_matches_mujoco():
    wrap = wrap_equilibrium_vs_mujoco()
    # A wrap: three links of the middle and distal sections touch it, in both engines.
    assert len(wrap["contacts_drake"]) >= 3
    assert wrap["contacts_drake"] == wrap["contacts_mujoco"]
    assert wrap["residual"] < 1e-3  # N m, against 2 N m torques
    assert wrap["mujoco_speed"] < 1e-4
    assert wrap["error_rad"] <= 5e-3  # the bench's target is 0.02; it measures 7.6e-4
    # Not trivially equal: the wrap bends the distal joints far from straight.
    assert np.abs(wrap["q_drake"]).max() > 0.3


def test_the_static_equilibrium_without_contact_is_the_springs():
    model = octarm_wrap_model()
    contact = BodyContact(model, ContactScene())
    tau = np.linspace(-0.5, 0.5, model.nq)
    q, residual = static_contact_equilibrium(contact, tau, steps=2)
    assert q == pytest.approx(model.rest_q + tau / model.stiffness, abs=1e-9)
    assert residual < 1e-9


def test_the_static_equilibrium_refuses_friction_and_bad_torques():
    model = octarm_wrap_model()
    rough = BodyContact(model, ContactScene([ObstacleConfig(friction=0.5)]))
    with pytest.raises(ValueError, match="frictionless"):
        static_contact_equilibrium(rough, np.zeros(model.nq))
    smooth = BodyContact(model, ContactScene([ObstacleConfig(friction=0.0)]))
    with pytest.raises(ValueError, match="tau"):
        static_contact_equilibrium(smooth, np.zeros(3))
    with pytest.raises(ValueError, match="steps"):
        static_contact_equilibrium(smooth, np.zeros(model.nq), steps=0)
