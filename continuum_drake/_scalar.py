"""Scalar helpers shared by the scalar-generic (float, AutoDiffXd, Expression) code.

Branches that depend on a value (series expansions near a singularity) must be taken
on the value for float and AutoDiffXd and symbolically (``if_then_else``) for
Expression, so that a symbolic result stays valid everywhere.
"""

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Optional, Union

import numpy as np
from pydrake import symbolic
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable, if_then_else

Scalar = Union[float, AutoDiffXd, Expression]
"""A scalar of the scalar-generic code: float, AutoDiffXd or symbolic Expression."""

ScalarVector = Union[np.ndarray, Sequence[Scalar]]
"""A 1-D array (float or object dtype) or a sequence of ``Scalar``."""

ScalarArrayLike = Union[np.ndarray, Sequence[Scalar], Scalar]
"""An array (float or object dtype), a sequence or a single one of ``Scalar``."""


def is_symbolic(x: object) -> bool:
    """True if ``x`` is a pydrake symbolic Expression or Variable."""
    return isinstance(x, (Expression, Variable))


def numeric_value(x: Union[Scalar, Variable]) -> Optional[float]:
    """The float value of a scalar, or None for a non-constant Expression."""
    if isinstance(x, AutoDiffXd):
        return x.value()
    if is_symbolic(x):
        e = Expression(x) if isinstance(x, Variable) else x
        if len(e.GetVariables()) == 0:
            return e.Evaluate()
        return None
    return float(x)


def select_below(
    t: Union[Scalar, Variable],
    threshold: float,
    below: Callable[[Scalar], Scalar],
    above: Callable[[Scalar], Scalar],
) -> Scalar:
    """``below(t)`` where t < threshold, else ``above(t)``; symbolic-safe.

    ``below`` and ``above`` are callables so that only the needed branch is evaluated
    for float and AutoDiffXd (the other may be singular there).
    """
    if is_symbolic(t):
        t = Expression(t) if isinstance(t, Variable) else t
        return if_then_else(t < threshold, below(t), above(t))
    value = t.value() if isinstance(t, AutoDiffXd) else t
    return below(t) if value < threshold else above(t)


def sqrt(x: Scalar) -> Scalar:
    """Square root for float, AutoDiffXd and Expression (numpy warns on Expression)."""
    if is_symbolic(x):
        return symbolic.sqrt(x)
    return np.sqrt(x)


def check_finite(name: str, *values: ScalarArrayLike) -> None:
    """Raise ValueError naming ``name`` if any numeric value is NaN or infinite."""
    for x in values:
        for xi in np.ravel(np.asarray(x, dtype=object)):
            value = numeric_value(xi)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")


def check_positive(name: str, x: Scalar) -> None:
    """Raise ValueError naming ``name`` unless x is finite and > 0 (symbolic passes)."""
    check_finite(name, x)
    value = numeric_value(x)
    if value is not None and not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")


def as_array(values: Iterable[Scalar]) -> np.ndarray:
    """np.array of scalars: float dtype when all are floats, object dtype otherwise."""
    flat = list(values)
    if all(isinstance(x, (float, int, np.floating, np.integer)) for x in flat):
        return np.array(flat, dtype=float)
    return np.array(flat, dtype=object)


SYMBOLIC_SCALARS = [float, AutoDiffXd, Expression]
"""Scalar types of the loop's systems whose math has a symbolic form (``ToSymbolic()``)."""

SYSTEM_SCALARS = [float, AutoDiffXd]
"""Scalar types of the teleoperation loop's systems (their value-dependent branches, stops
and saturations, have no symbolic form): enough for ``Diagram.ToAutoDiffXd()``."""


def values(x: ScalarArrayLike) -> np.ndarray:
    """Float array of the values of an array of float or AutoDiffXd scalars."""
    x = np.asarray(x)
    if x.dtype != object:
        return x.astype(float)
    return np.array([numeric_value(xi) for xi in x.ravel()], dtype=float).reshape(x.shape)


def all_finite(x: ScalarArrayLike) -> bool:
    """True if every value of an array of float, AutoDiffXd or Expression scalars is finite (a
    non-constant Expression has no value to check and counts as finite)."""
    x = np.asarray(x)
    if x.dtype != object:
        return math.isfinite(x.sum()) or bool(
            np.isfinite(x).all()
        )  # one reduction in the common case
    for xi in x.ravel():
        value = numeric_value(xi)
        if value is not None and not math.isfinite(value):
            return False
    return True


def as_expression(x: Union[float, Variable, Expression]) -> Expression:
    """x as a symbolic Expression (from a float, a Variable or an Expression)."""
    return x if isinstance(x, Expression) else Expression(x)


def floor_at(x: ScalarArrayLike, floor: float) -> np.ndarray:
    """Elementwise max(x, floor) for arrays of float, AutoDiffXd or Expression."""
    x = np.asarray(x)
    if x.dtype != object or not any(is_symbolic(xi) for xi in x.ravel()):
        return np.maximum(x, floor)
    return np.array(
        [symbolic.max(as_expression(xi), floor) for xi in x.ravel()], dtype=object
    ).reshape(x.shape)


def differs(a: ScalarArrayLike, b: ScalarArrayLike) -> bool:
    """``(a != b).any()`` for arrays of float or AutoDiffXd. For AutoDiffXd, entries with equal
    values but different derivatives differ too: at an exact equilibrium every value repeats,
    while on the nearby trajectories the derivatives describe, the entries do change."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != object and b.dtype != object:
        return bool((a != b).any())
    for x, y in zip(a.ravel(), b.ravel()):
        x, y = _as_autodiff(x), _as_autodiff(y)
        if x.value() != y.value():
            return True
        dx, dy = x.derivatives(), y.derivatives()
        n = max(dx.size, dy.size)
        if not np.array_equal(np.pad(dx, (0, n - dx.size)), np.pad(dy, (0, n - dy.size))):
            return True
    return False


def _as_autodiff(x):
    return x if isinstance(x, AutoDiffXd) else AutoDiffXd(float(x))
