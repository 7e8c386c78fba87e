"""One validator for parameters and configurations: clear ``ValueError``s naming the field.

Configuration dataclasses call ``require`` in ``__post_init__``; ``validate_config`` re-runs
every nested ``__post_init__`` (bottom-up), which ``load_config`` needs because
``pydrake.common.yaml.yaml_load_typed`` assigns fields after construction.
"""

import dataclasses
import math
import numbers


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def require(name, value, condition=lambda x: True, accepted="a finite number"):
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite real number for which
    ``condition(value)`` holds; ``accepted`` describes the accepted range in the message."""
    if not (_is_number(value) and condition(value)):
        raise ValueError(f"{name} must be {accepted}, got {value!r}")


def require_positive(name, value):
    """``value`` finite and > 0."""
    require(name, value, lambda x: x > 0, "a finite number > 0")


def require_nonnegative(name, value):
    """``value`` finite and >= 0."""
    require(name, value, lambda x: x >= 0, "a finite number >= 0")


def require_int(name, value, minimum=None):
    """``value`` an integer (not a bool), at least ``minimum`` if given."""
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool)) or (
            minimum is not None and value < minimum):
        bound = "" if minimum is None else f" >= {minimum}"
        raise ValueError(f"{name} must be an integer{bound}, got {value!r}")


def require_choice(name, value, choices):
    """``value`` one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")


def require_instance(name, value, cls):
    """``value`` an instance of ``cls`` (a nested configuration of the right type)."""
    if not isinstance(value, cls):
        raise ValueError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")


def require_vector(name, value, size=None, condition=lambda x: True, accepted="finite numbers"):
    """``value`` a sequence of finite numbers (``size`` of them if given), each satisfying
    ``condition``."""
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {accepted}, got {value!r}") from None
    if (size is not None and len(items) != size) or not all(_is_number(x) and condition(x) for x in items):
        count = "" if size is None else f"{size} "
        raise ValueError(f"{name} must be {count}{accepted}, got {value!r}")


def validate_config(config):
    """Re-run ``__post_init__`` of ``config`` and of every dataclass nested in it (lists
    included), innermost first; returns ``config``."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        for f in dataclasses.fields(config):
            value = getattr(config, f.name)
            for item in value if isinstance(value, (list, tuple)) else (value,):
                validate_config(item)
        post_init = getattr(config, "__post_init__", None)
        if post_init is not None:
            post_init()
    return config
