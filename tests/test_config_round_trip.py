"""Every configuration class of the package survives save, load and save unchanged (property
tested: valid configurations drawn by changing the defaults' fields, nested ones included)."""

import dataclasses
import importlib
import os
import pkgutil
import typing
from types import NoneType, UnionType

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import continuum_drake
from continuum_drake.config_io import load_config, save_config

SKIPPED_PACKAGES = ("continuum_drake.tools", "continuum_drake.distributed.lcmtypes")
"""The tools parse arguments rather than configurations; lcm-gen's classes are not dataclasses."""


YAML_TYPES = (bool, int, float, str, list, typing.Union, UnionType, NoneType)


def yaml_type(annotation):
    """True if a field of ``annotation`` holds what YAML carries: numbers, strings, lists,
    optional and union fields, and nested dataclasses (not tuples, dicts, arrays or bytes)."""
    origin = typing.get_origin(annotation) or annotation
    if isinstance(origin, type) and dataclasses.is_dataclass(origin):
        return True
    if annotation.__class__.__name__ == "pybind11_type":
        return True  # Drake's own serializable configurations (SimulatorConfig)
    return origin in YAML_TYPES and all(yaml_type(a) for a in typing.get_args(annotation))


def configuration_classes():
    """Every configuration class of the package: a (mutable) dataclass whose fields all have
    defaults and hold what YAML carries. Frozen dataclasses are presets and handles, and
    dataclasses with tuple, dict or array fields are results and run-time state, not
    configurations."""
    found = {}
    for info in pkgutil.walk_packages(continuum_drake.__path__, "continuum_drake."):
        if info.name.startswith(SKIPPED_PACKAGES) or info.name.endswith(".env"):
            continue
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if (
                isinstance(value, type)
                and dataclasses.is_dataclass(value)
                and value.__module__ == module.__name__
                and not value.__name__.startswith("_")
            ):
                fields = dataclasses.fields(value)
                hints = typing.get_type_hints(value)
                defaults = all(
                    f.default is not dataclasses.MISSING
                    or f.default_factory is not dataclasses.MISSING
                    for f in fields
                )
                carried = all(yaml_type(hints[f.name]) for f in fields)
                if fields and defaults and carried and not value.__dataclass_params__.frozen:
                    found[f"{value.__module__}.{value.__qualname__}"] = value
    return found


CLASSES = configuration_classes()

NUMBERS = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([0.0, 1e-9, 0.5, 2.0, 1e6])
)


def values_of(annotation, default, depth=0):
    """A strategy for values of ``annotation`` (the default among them)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, UnionType):
        members = [a for a in args if a is not NoneType]
        options = [
            values_of(
                a,
                default if isinstance(default, a if isinstance(a, type) else object) else None,
                depth,
            )
            for a in members
        ]
        if NoneType in args:
            options.append(st.none())
        return st.one_of(*options)
    if origin is list:
        (item,) = args
        return st.lists(values_of(item, None, depth + 1), max_size=3)
    if annotation is bool:
        return st.booleans()
    if annotation is int:
        return st.integers(0, 50)
    if annotation is float:
        return NUMBERS
    if annotation is str:
        return st.just(default) if isinstance(default, str) else st.text(max_size=5)
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation) and depth < 3:
        base = default if isinstance(default, annotation) else annotation()
        return mutated(base, depth + 1)
    return st.just(default)


def mutated(base, depth=0):
    """Instances of ``type(base)`` with up to three fields drawn anew (invalid draws rejected)."""
    fields = [f for f in dataclasses.fields(base) if f.init]
    if not fields:  # e.g. DirectChannelConfig: nothing to draw
        return st.just(base)
    hints = typing.get_type_hints(type(base))

    @st.composite
    def draw(draw_value):
        changes = {}
        for f in draw_value(
            st.lists(st.sampled_from(fields), max_size=3, unique_by=lambda f: f.name)
        ):
            changes[f.name] = draw_value(values_of(hints[f.name], getattr(base, f.name), depth))
        try:
            return dataclasses.replace(base, **changes)
        except (ValueError, TypeError):
            return None

    return draw()


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_every_configuration_saves_loads_and_saves_unchanged(name):
    cls = CLASSES[name]
    try:
        base = cls()
    except (ValueError, TypeError) as error:  # a default that needs arguments is no configuration
        pytest.skip(f"{name}() needs arguments: {error}")

    @settings(
        max_examples=int(os.environ.get("ROUND_TRIP_EXAMPLES", "25")),
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
    )
    @given(mutated(base))
    def round_trip(config):
        assume(config is not None)
        text = save_config(config)
        loaded = load_config(cls, data=text)
        assert type(loaded) is cls
        assert save_config(loaded) == text

    round_trip()


def test_the_classes_found_include_those_the_issue_names():
    names = {name.rsplit(".", 1)[1] for name in CLASSES}
    assert {
        "TeleopConfig",
        "KmfConfig",
        "LinkParams",
        "HoldIntent",
        "SweepIntent",
        "RobotConfig",
        "WaveChannelConfig",
        "ModelMediatedChannelConfig",
        "DistributedConfig",
    } <= names
    assert len(CLASSES) >= 30


def test_nested_list_fields_load_back():
    """Outages, KMF goals and intent holds (lists, lists of lists, optional lists) reload."""
    from continuum_drake.kmf import KmfConfig
    from continuum_drake.network import LinkParams
    from continuum_drake.teleop import HoldIntent, SweepIntent, TeleopConfig

    hold = [0.0, 0.0, 0.15] * 3
    for config in (
        LinkParams(outages=[[1.0, 2.0], [3.0, 3.5]]),
        KmfConfig(goals=[[0.0, 0.1, 0.9], [0.05, 0.1, 0.9]]),
        TeleopConfig(intent=HoldIntent(configuration=hold)),
        TeleopConfig(
            intent=SweepIntent(hold=hold), master_to_slave=LinkParams(outages=[[1.0, 2.0]])
        ),
    ):
        text = save_config(config)
        assert save_config(load_config(type(config), data=text)) == text
