"""Load a ``diagrams/`` script as a module, so tests call its ``main([...])`` in-process."""

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_script(name):
    """The module of ``diagrams/<name>.py``."""
    spec = importlib.util.spec_from_file_location(f"diagrams_{name}", os.path.join(ROOT, "diagrams", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
