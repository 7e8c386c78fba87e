"""The project's run-time error: ``SimulationError`` (a ``ValueError``) names the system, the
port or state, and the simulated time, so that a diverged or bad-input run ends with an exception
a caller can catch, never with the ``SystemExit`` Drake's own assertions give."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Mapping

    from pydrake.systems.framework import ContextBase, SystemBase


class SimulationError(ValueError):
    """A system met a non-finite input or state, or diverged, during a simulation."""


def system_error(
    system: "SystemBase", what: str, context: "ContextBase", detail: str = ""
) -> SimulationError:
    """A ``SimulationError``: "<Class> '<name>' <what> at t = <time> s[: detail]" (``system`` and
    ``context`` of any scalar type)."""
    from continuum_drake._scalar import numeric_value

    kind = type(system).__name__.split("_")[0]
    time = numeric_value(context.get_time())
    message = f"{kind} '{system.get_name()}' {what} at t = {time:.6g} s"
    return SimulationError(message + (f": {detail}" if detail else ""))


def require_bounded_inputs(
    system: "SystemBase", context: "ContextBase", inputs: "Mapping[str, object]", bound: float
) -> None:
    """Raise ``system_error`` naming the first of ``inputs`` ({port name: value vector}, any
    scalar type) that is not finite or has an entry beyond +-``bound``."""
    import numpy as np

    from continuum_drake._scalar import all_finite, values

    for name, value in inputs.items():
        if not all_finite(value) or np.abs(values(value)).max() > bound:
            raise system_error(
                system,
                f"input port '{name}' is not finite or beyond +-{bound:g}",
                context,
                str(values(value)),
            )
