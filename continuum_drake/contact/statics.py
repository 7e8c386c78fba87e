"""The static equilibrium of a PCC robot against frictionless obstacles: the minimum of its
potential energy, the springs' less the work of constant joint torques plus the contact's
penalty energy k/2 sum d^2 (docs/contact.md)."""

from typing import Optional

import numpy as np
from scipy.optimize import least_squares, minimize

from continuum_drake.contact.body_contact import BodyContact
from continuum_drake.validation import require_vector


def static_contact_equilibrium(
    contact: BodyContact, tau: np.ndarray, q0: Optional[np.ndarray] = None, steps: int = 20
) -> tuple[np.ndarray, float]:
    """q at which ``contact.model``'s springs balance the joint torques ``tau`` [N m] and
    ``contact``'s forces, loaded quasi-statically from ``q0`` (default the model's rest): the
    torque grows in ``steps`` equal steps, each solved from the last (a large step could carry
    a link through an obstacle to another equilibrium). Each step minimises the potential
    energy V = 1/2 (q - q_rest)^T K (q - q_rest) - tau^T q + k/2 sum d^2 (BFGS; its gradient is
    the static residual E(q) - tau - tau_contact(q)), then polishes that residual (trust-region
    least squares). Returns (q, the largest residual entry [N m]). ValueError for a scene with
    friction (the equilibrium then depends on the path) or movable obstacles, a model with
    gravity (not in V), or a contact at ``max_force`` (its energy is not the penalty's)."""
    model = contact.model
    tau = np.asarray(require_vector("tau", tau, model.nq), dtype=float)
    q = model.rest_q.copy() if q0 is None else np.asarray(require_vector("q0", q0, model.nq))
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if any(o.friction != 0.0 for o in contact.scene.obstacles):
        raise ValueError("contact.scene: the static equilibrium needs frictionless obstacles")
    contact.scene.require_fixed("contact.scene")
    if np.any(np.asarray(model.gravity) != 0.0):
        raise ValueError("contact.model: the static equilibrium is of a model without gravity")
    context = contact.CreateDefaultContext()
    port = contact.GetInputPort("state")
    k = contact.params.stiffness

    def residual(q, load):
        port.FixValue(context, np.concatenate([q, np.zeros_like(q)]))
        tau_contact = contact.GetOutputPort("generalized_force").Eval(context)
        return model.static_residual(q, load + tau_contact)

    def energy(q, load):
        gradient = residual(q, load)
        penalty = sum(0.5 * k * c.penetration**2 for c in contact.contacts(context))
        spring = 0.5 * (q - model.rest_q) @ model.elastic_forces(q)
        return spring - load @ q + penalty, gradient

    for step in range(1, steps + 1):
        load = tau * step / steps
        start = minimize(
            energy, q, (load,), jac=True, method="BFGS", options={"gtol": 1e-9, "maxiter": 5000}
        )
        q = least_squares(residual, start.x, args=(load,), xtol=1e-14, ftol=1e-14, gtol=1e-14).x
    final = float(np.abs(residual(q, tau)).max())
    if any(np.linalg.norm(c.force) >= contact.params.max_force for c in contact.contacts(context)):
        raise ValueError(
            "contact.params.max_force: a contact of the equilibrium is held at max_force, where "
            "the force is no longer the energy's gradient; raise max_force"
        )
    return q, final


__all__ = ["static_contact_equilibrium"]
