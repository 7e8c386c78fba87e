"""Deprecated aliases: names that moved to the experiments layer stay importable from where the
README showed them, resolved on first use with a ``DeprecationWarning``."""

import importlib
import warnings


def moved_names(module, names, new_module):
    """A module ``__getattr__`` for ``module`` that resolves each of ``names`` from
    ``new_module`` (imported only then) and warns; any other name is an AttributeError."""

    def __getattr__(name):
        if name in names:
            warnings.warn(f"{module}.{name} moved to {new_module}.{name}", DeprecationWarning, stacklevel=2)
            return getattr(importlib.import_module(new_module), name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
