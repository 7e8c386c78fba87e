"""One validator for parameters and configurations: clear ``ValueError``s naming the field.

Error convention (the whole package): a rejected argument, field or input raises
``ValueError`` -- for a wrong *type* too (a string, a bool, ``None`` or a list where a number is
expected), not ``TypeError`` -- so one ``except ValueError`` catches every invalid input. The
message starts with the argument's name and says what it accepts, e.g. ``rate must be a finite
number > 0, got 'fast'``. (``SimulationError`` and the like are ``ValueError`` subclasses.)

What counts as what:

* a *number* is a real scalar that is not a bool: Python ``int``/``float``, numpy scalars
  (``np.float32``, ``np.int64``, ...), ``fractions.Fraction``; it must be finite (not NaN, not
  +-inf, and an int small enough for a float). Strings such as ``"1.5"`` are not numbers.
* an *integer* is an ``int`` or numpy integer, not a bool and not a float (``2.5`` and ``2.0``
  are rejected: counts and seeds are integers).
* a *bool* is ``True``/``False`` (or ``np.bool_``): ``"no"``, ``0`` and ``1`` are not.
* a *vector* is a list, tuple or 1-D array of numbers (not a string, dict or set).

Configuration dataclasses call ``require_fields(self)`` (every field against its annotation:
bool, int, float, str, a nested configuration class, Optional and List of those) and the
range checks below in ``__post_init__``; ``validate_config`` re-runs every nested
``__post_init__`` (bottom-up), which ``config_io.load_config`` needs because
``pydrake.common.yaml.yaml_load_typed`` assigns fields after construction.
"""

import dataclasses
import math
import numbers
import re
import types
import typing
from collections.abc import Callable, Collection, Iterable
from typing import Optional, TypeVar, Union

import numpy as np

_Config = TypeVar("_Config")

_REPR_LIMIT = 200


def _show(value):
    """repr(value), shortened to a readable length."""
    try:
        text = repr(value)
    except Exception:  # a broken __repr__ must not hide the real error
        text = f"<{type(value).__name__}>"
    return text if len(text) <= _REPR_LIMIT else text[: _REPR_LIMIT - 5] + " ...>"


def is_real(value: object) -> bool:
    """True for a real scalar that is not a bool (Python or numpy number types)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_number(value: object) -> bool:
    """True for a finite real scalar that is not a bool (see the module docstring)."""
    if not is_real(value):
        return False
    try:
        return math.isfinite(value)
    except (OverflowError, TypeError, ValueError):  # an int beyond float range
        return False


def is_integer(value: object) -> bool:
    """True for an int or numpy integer that is not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def require(
    name: str,
    value: object,
    condition: Callable[[float], bool] = lambda x: True,
    accepted: str = "a finite number",
) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite real number for which
    ``condition(value)`` holds; ``accepted`` describes the accepted range in the message."""
    ok = is_number(value)
    if ok:
        try:
            ok = bool(condition(value))
        except (TypeError, ValueError, ArithmeticError):
            ok = False
    if not ok:
        raise ValueError(f"{name} must be {accepted}, got {_show(value)}")


def require_positive(name: str, value: object) -> None:
    """``value`` finite and > 0."""
    require(name, value, lambda x: x > 0, "a finite number > 0")


def require_nonnegative(name: str, value: object) -> None:
    """``value`` finite and >= 0."""
    require(name, value, lambda x: x >= 0, "a finite number >= 0")


def require_between(name: str, value: object, low: float, high: float, unit: str = "") -> float:
    """``value`` a finite number in [``low``, ``high``] (``unit`` names its unit in the
    message); returns it as a float. For magnitudes whose tiny or huge but finite values would
    overflow, divide by zero or run for ever downstream."""
    accepted = f"a number in [{low:g}, {high:g}]" + (f" [{unit}]" if unit else "")
    require(name, value, lambda x: low <= x <= high, accepted)
    return float(value)


TIME_RANGE = (1e-6, 1e7)
"""Every period, time step, interval, timeout and duration [s]: from a microsecond to about four
months. Beyond it a run hangs (10^300 steps), overflows or divides by zero."""

RATE_RANGE = (1e-6, 1e7)
"""Every loop, packet and polling rate [Hz], and every rate of change (rad/s, m/s, N/s, 1/s)."""

LENGTH_RANGE = (1e-6, 1e3)
"""Every radius and size of a robot's part [m]: from a micrometre to a kilometre."""


def require_time(name: str, value: object, zero: bool = False) -> float:
    """``value`` a time [s] in ``TIME_RANGE`` (or exactly 0 when ``zero``); returns it as a
    float."""
    if zero and is_number(value) and value == 0:
        return 0.0
    accepted = f"a time in [{TIME_RANGE[0]:g}, {TIME_RANGE[1]:g}] s" + (" or 0" if zero else "")
    require(name, value, lambda x: TIME_RANGE[0] <= x <= TIME_RANGE[1], accepted)
    return float(value)


def require_rate(name: str, value: object) -> float:
    """``value`` a rate in ``RATE_RANGE`` (Hz, or units per second); returns it as a float."""
    return require_between(name, value, *RATE_RANGE, "per s")


def require_int(
    name: str, value: object, minimum: Optional[int] = None, maximum: Optional[int] = None
) -> None:
    """``value`` an integer (int or numpy integer; not a bool, not a float), in
    [``minimum``, ``maximum``] where given."""
    if (
        not is_integer(value)
        or (minimum is not None and value < minimum)
        or (maximum is not None and value > maximum)
    ):
        bound = "" if minimum is None else f" >= {minimum}"
        bound += "" if maximum is None else (" and" if bound else "") + f" <= {maximum}"
        raise ValueError(f"{name} must be an integer{bound}, got {_show(value)}")


def require_bool(name: str, value: object) -> None:
    """``value`` True or False (``np.bool_`` too); not a string such as "no", not 0 or 1."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {_show(value)}")


def require_str(name: str, value: object, nonempty: bool = False) -> None:
    """``value`` a string (non-empty if ``nonempty``)."""
    if not isinstance(value, str) or (nonempty and not value):
        raise ValueError(
            f"{name} must be a {'non-empty ' if nonempty else ''}string, got {_show(value)}"
        )


def require_choice(name: str, value: object, choices: Iterable[object]) -> None:
    """``value`` one of ``choices``."""
    choices = tuple(choices)
    try:
        ok = any(
            value == c
            for c in choices
            if isinstance(value, (bool, np.bool_)) == isinstance(c, bool)
        )
    except (TypeError, ValueError):  # e.g. an array compared with a string
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {choices}, got {_show(value)}")


def require_instance(name: str, value: object, cls: Union[type, tuple[type, ...]]) -> None:
    """``value`` an instance of ``cls`` (a nested configuration of the right type)."""
    if not isinstance(value, cls):
        names = " or ".join(c.__name__ for c in cls) if isinstance(cls, tuple) else cls.__name__
        raise ValueError(f"{name} must be a {names}, got {type(value).__name__} {_show(value)}")


def _items(name, value, accepted):
    """The entries of a list, tuple or 1-D array ``value``; ``ValueError`` otherwise."""
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            raise ValueError(
                f"{name} must be a sequence of {accepted}, got a 0-d array {_show(value)}"
            )
        return list(value)  # a 2-D array is a sequence of rows
    if isinstance(value, (str, bytes, dict, set, frozenset)) or not hasattr(value, "__iter__"):
        raise ValueError(f"{name} must be a sequence of {accepted}, got {_show(value)}")
    try:
        return list(value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {accepted}, got {_show(value)}") from None


def require_vector(
    name: str,
    value: object,
    size: Optional[int] = None,
    condition: Callable[[float], bool] = lambda x: True,
    accepted: str = "finite numbers",
    min_size: int = 0,
) -> np.ndarray:
    """``value`` a list, tuple or 1-D array of finite numbers (``size`` of them if given, at
    least ``min_size``), each satisfying ``condition``. Returns the entries as a float array."""
    items = _items(name, value, accepted)

    def good(x):
        if not is_number(x):
            return False
        try:
            return bool(condition(x))
        except (TypeError, ValueError, ArithmeticError):
            return False

    if (
        (size is not None and len(items) != size)
        or len(items) < min_size
        or not all(good(x) for x in items)
    ):
        count = "" if size is None else f"{size} "
        least = f" (at least {min_size})" if min_size and size is None else ""
        raise ValueError(f"{name} must be {count}{accepted}{least}, got {_show(value)}")
    return np.array(items, dtype=float)


# ------------------------------------------------------------------ annotated fields
def _check_annotation(name, value, annotation):
    """``value`` matches ``annotation`` (bool, int, float, str, a class, Optional/Union/List
    of those); other annotations are not checked here."""
    origin = typing.get_origin(annotation)
    if annotation is bool:
        require_bool(name, value)
    elif annotation is int:
        require_int(name, value)
    elif annotation is float:
        require(name, value)
    elif annotation is str:
        require_str(name, value)
    elif origin in (typing.Union, types.UnionType):
        members = typing.get_args(annotation)
        errors = []
        for member in members:
            if member is type(None):
                if value is None:
                    return
                continue
            try:
                _check_annotation(name, value, member)
                return
            except ValueError as error:
                errors.append(error)
        if value is None:
            raise ValueError(f"{name} must not be None")
        raise (
            errors[0]
            if len(errors) == 1
            else ValueError(
                f"{name} must be one of "
                f"{tuple(getattr(m, '__name__', str(m)) for m in members)}, got {_show(value)}"
            )
        )
    elif origin in (list, tuple) or annotation in (list, tuple):
        args = typing.get_args(annotation)
        items = _items(name, value, "entries")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(items) != len(args):
                raise ValueError(f"{name} must have {len(args)} entries, got {_show(value)}")
            for i, (item, arg) in enumerate(zip(items, args)):
                _check_annotation(f"{name}[{i}]", item, arg)
        elif args:
            for i, item in enumerate(items):
                _check_annotation(f"{name}[{i}]", item, args[0])
    elif isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        require_instance(name, value, annotation)
    elif isinstance(annotation, type) and annotation.__module__.startswith("pydrake"):
        require_instance(name, value, annotation)


_XML_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*\Z")


def require_xml_name(name: str, value: object) -> str:
    """``value`` if it is a name every exporter can write into an XML attribute unescaped and
    every reader accepts (letters, digits, '_', '.', '-', not starting with a digit, '.' or
    '-'); ``ValueError`` naming ``name`` otherwise."""
    if not isinstance(value, str) or not _XML_NAME.match(value):
        raise ValueError(
            f"{name} must be a non-empty string of letters, digits, '_', '.' or '-' (not starting "
            f"with a digit, '.' or '-'), got {value!r:.100}"
        )
    return value


def require_fields(config: object, skip: Collection[str] = ()) -> None:
    """Check every field of the dataclass instance ``config`` against its annotation: bools are
    bools, ints integers, floats finite numbers, strs strings, nested configurations of their
    class, ``Optional``/``List`` entries likewise (``ValueError`` naming the field). Fields in
    ``skip`` are left to the caller."""
    for f in dataclasses.fields(config):
        if f.name not in skip and not isinstance(f.type, str):
            _check_annotation(f.name, getattr(config, f.name), f.type)


def validate_config(config: _Config) -> _Config:
    """Re-run ``__post_init__`` of ``config`` and of every dataclass nested in it (lists
    included), innermost first; returns ``config``."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        for f in dataclasses.fields(config):
            value = getattr(config, f.name)
            items = list(enumerate(value)) if isinstance(value, (list, tuple)) else [(None, value)]
            for index, item in items:
                if dataclasses.is_dataclass(item) and not isinstance(item, type):
                    try:
                        validate_config(item)
                    except ValueError as error:  # name the path: "params: seed must be ..."
                        where = f.name if index is None else f"{f.name}[{index}]"
                        raise ValueError(f"{where}: {error}") from error
        post_init = getattr(config, "__post_init__", None)
        if post_init is not None:
            post_init()
    return config
