"""Configurations to and from YAML with Drake's ``pydrake.common.yaml`` (``yaml_load_typed``,
``yaml_dump_typed``), validated after loading."""

import re
from typing import Optional, TypeVar

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from continuum_drake.validation import validate_config

_Config = TypeVar("_Config")


def load_config(
    schema: type[_Config], filename: Optional[str] = None, data: Optional[str] = None
) -> _Config:
    """A ``schema`` dataclass (e.g. ``TeleopConfig``) from a YAML file or string: fields the
    YAML omits keep their defaults; every nested field is validated (``ValueError`` naming it).
    Union fields take a tag: ``intent: !SweepIntent {theta: 0.5}``."""
    if (filename is None) == (data is None):
        raise ValueError("give exactly one of filename and data")
    try:
        config = yaml_load_typed(schema=schema, filename=filename, data=data)
    except (
        RuntimeError,
        TypeError,
        KeyError,
        ValueError,
        AssertionError,
        AttributeError,
        OSError,
        yaml.YAMLError,
    ) as error:
        where = filename if filename is not None else "the YAML data"
        try:
            text = open(filename).read() if filename is not None else data
        except OSError:
            text = ""
        raise ValueError(
            f"{where} is not a valid {schema.__name__}: {error}{_where(text, str(error))}"
        ) from error
    return validate_config(config)


def _where(text, message):
    """ " (line N: ...)" for the first YAML line holding the value a conversion error quotes; when
    no line does and the YAML is one line, that line."""
    match = re.search(r"'([^']*)'\s*$", message)
    if match is not None and match.group(1):
        for number, line in enumerate(text.splitlines(), start=1):
            if re.search(
                r"[:\[{,\s]\s*" + re.escape(match.group(1)) + r"\s*[,}\]]?\s*$", line.split("#")[0]
            ):
                return f" (line {number}: {line.strip()})"
    lines = [
        line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")
    ]
    return f" (in: {lines[0].strip()})" if len(lines) == 1 else ""


def save_config(config: object) -> str:
    """The YAML text of ``config`` (a dataclass), loadable by ``load_config``."""
    return yaml_dump_typed(config)


def _simulator_config(fields):
    """A ``SimulatorConfig`` from its fields (the pickle reducer's constructor)."""
    from pydrake.systems.analysis import SimulatorConfig

    return SimulatorConfig(**fields)


def _reduce_simulator_config(config):
    names = (
        "integration_scheme",
        "max_step_size",
        "accuracy",
        "use_error_control",
        "start_time",
        "target_realtime_rate",
        "publish_every_time_step",
    )
    return _simulator_config, ({name: getattr(config, name) for name in names},)


def _register_pickling():
    """Let configurations holding Drake's ``SimulatorConfig`` pickle (to worker processes)."""
    import copyreg

    from pydrake.systems.analysis import SimulatorConfig

    copyreg.pickle(SimulatorConfig, _reduce_simulator_config)


_register_pickling()
