"""Fuzz suite ("Never crash, fail safe"): property tests that drive the public constructors and
functions with NaN, inf, zero, negative, huge, wrong-shape, wrong-type and empty values.

Every call must end in one of two ways (``outcome``):

* a ``ValueError`` (the package's convention, ``continuum_drake.validation``: wrong types too)
  whose message names the argument (as a word), or
* a finite result (no NaN or inf anywhere in it), within the documented range.

Never a process exit (pydrake turns Drake assertion failures into ``SystemExit``: caught and
failed here explicitly), never a hang (every call runs under a SIGALRM time limit), never an
exception of another kind (``TypeError``, ``IndexError``, ...: the test fails on them). The
calls that go through Drake's C++ (YAML parsing, systems) are also run once in a child process
(``test_nasty_inputs_do_not_kill_a_child_process``), so a crash there is reported, not fatal.
Hypothesis runs derandomized with a bounded number of examples and a deadline: the file takes
well under a minute.

The tests marked ``xfail(strict=True)`` hold modules outside this suite's scope (haptoct, slave,
teleop.config, config_io) to the same contract; their reasons list what fails today. When a fix
lands they XPASS, which fails the run: then remove the marker.
"""

import contextlib
import dataclasses
import math
import numbers
import os
import re
import signal
import subprocess
import sys
import textwrap
import types
import typing
from datetime import timedelta

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import SimulatorConfig

from continuum_drake import kinematics
from continuum_drake.analysis import critical_value
from continuum_drake.config_io import load_config, save_config
from continuum_drake.experiments.delay_stability import (
    DelayStabilityStudy,
    ValidationPoint,
    WaveCase,
)
from continuum_drake.experiments.estimator_validation import EstimatorValidation, StaticCase
from continuum_drake.experiments.kinematics_shapes import KinematicsShapes, NamedShape, SectionShape
from continuum_drake.experiments.kmf_tracking import KmfCase, KmfStudy
from continuum_drake.experiments.pcc_steps import Experiment, PccStepStudy, Signal
from continuum_drake.experiments.search_studies import SearchStudy, SlabSettings
from continuum_drake.haptoct import ImpedanceParams
from continuum_drake.kmf import MAPPINGS, IntegratorParams, KmfMemory, KmfParams, mapping_matrix
from continuum_drake.kmf.loop import KmfConfig
from continuum_drake.network import EstimatorParams, LinkParams, RendererParams
from continuum_drake.params import OCTARM, OCTARM_CH3, HaptOctParams, SectionParams, TendrilParams
from continuum_drake.pcc import PccModel
from continuum_drake.search import Dof, SearchProblem, image_features
from continuum_drake.slave import SlaveControllerParams, SurfaceParams
from continuum_drake.teleop import TeleopConfig
from continuum_drake.validation import is_integer, is_number, validate_config

FUZZ = settings(
    max_examples=200,
    deadline=timedelta(seconds=5),
    derandomize=True,
    database=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
        HealthCheck.data_too_large,
    ],
)
"""Bounded, reproducible runs (derandomized; no example database written)."""
FEW = settings(FUZZ, max_examples=60)

HANG_SECONDS = 10.0
"""A call that has not returned by then counts as a hang."""


# ---------------------------------------------------------------------------- the harness
class Hang(BaseException):
    """Raised by the alarm inside a call that takes longer than HANG_SECONDS (a BaseException,
    so that no ``except Exception`` in the code under test swallows it)."""


@contextlib.contextmanager
def time_limit(seconds=HANG_SECONDS):
    def alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s (a hang)")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class Rejected:
    """The outcome of a call that raised a ValueError naming its argument."""

    def __init__(self, message):
        self.message = message


def names_one_of(message, names):
    return any(
        re.search(rf"(?<![A-Za-z0-9_]){re.escape(n)}(?![A-Za-z0-9_])", message) for n in names
    )


def outcome(call, *names):
    """Run ``call()``: a ``Rejected`` for a ValueError whose message names one of ``names``
    (as a word), else its result, which must be finite. Fails the test on SystemExit, a hang,
    a ValueError that names none of ``names``, or a non-finite result."""
    try:
        with time_limit():
            result = call()
    except SystemExit as error:  # a Drake assertion: the process would have ended
        pytest.fail(f"SystemExit({error.code!r}) instead of a ValueError naming one of {names}")
    except Hang as error:
        pytest.fail(str(error))
    except ValueError as error:
        message = str(error)
        assert names_one_of(message, names), f"the ValueError names none of {names}: {message!r}"
        return Rejected(message)
    assert_finite(result)
    return result


def assert_finite(result, where="result"):
    """No NaN or inf in a number, an array or a (nested) tuple or list of them."""
    if isinstance(result, (tuple, list)):
        for i, item in enumerate(result):
            assert_finite(item, f"{where}[{i}]")
    elif isinstance(result, np.ndarray):
        if result.dtype == object:
            for i, item in enumerate(result.ravel()):
                assert_finite(item, f"{where}.flat[{i}]")
        elif result.dtype.kind in "fc":
            assert np.all(np.isfinite(result)), f"{where} is not finite: {result}"
    elif isinstance(result, numbers.Number) and not isinstance(result, bool):
        assert math.isfinite(abs(result)), f"{where} is not finite: {result}"


def well_formed(config):
    """Every field of an accepted configuration holds what its annotation says (bools are bools,
    ints integers, floats finite numbers, nested configurations their class), recursively; and
    ``validate_config`` accepts it again."""
    validate_config(config)
    for f in dataclasses.fields(config):
        _well_typed(f"{type(config).__name__}.{f.name}", getattr(config, f.name), f.type)


def _well_typed(name, value, annotation):
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is bool:
        assert isinstance(value, (bool, np.bool_)), f"{name} = {value!r} is not a bool"
    elif annotation is int:
        assert is_integer(value), f"{name} = {value!r} is not an integer"
    elif annotation is float:
        assert is_number(value), f"{name} = {value!r} is not a finite number"
    elif annotation is str:
        assert isinstance(value, str), f"{name} = {value!r} is not a str"
    elif origin in (typing.Union, types.UnionType):
        if value is not None:
            members = [a for a in args if a is not type(None)]
            if len(members) == 1:
                _well_typed(name, value, members[0])
    elif origin in (list, tuple) or annotation in (list, tuple):
        assert isinstance(value, (list, tuple, np.ndarray)), f"{name} = {value!r} is not a sequence"
        for i, item in enumerate(value):
            if args:
                _well_typed(f"{name}[{i}]", item, args[0])
            elif isinstance(item, numbers.Number):
                assert is_number(item), f"{name}[{i}] = {item!r} is not a finite number"
    elif dataclasses.is_dataclass(annotation):
        assert isinstance(value, annotation), (
            f"{name} is a {type(value).__name__}, not a {annotation.__name__}"
        )
        well_formed(value)


# ---------------------------------------------------------------------------- strategies
NAN, INF = float("nan"), float("inf")
finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
positive = st.floats(1e-3, 1e3)
numpy_scalars = st.one_of(
    st.floats(-1e3, 1e3, width=32).map(np.float32), st.integers(-1000, 1000).map(np.int64)
)
nonfinite = st.sampled_from([NAN, INF, -INF, np.float32("nan"), np.float64("-inf")])
huge = st.sampled_from([1e300, -1e300, 1.7976931348623157e308, 10**400, -(10**400), 2**63])
wrong_type = st.sampled_from(
    [
        "1.0",
        "no",
        "",
        None,
        True,
        False,
        np.bool_(True),
        [],
        [1.0],
        {},
        (),
        1j,
        np.zeros((2, 2)),
        np.array(1.5),
        b"1",
        object(),
    ]
)
bad_scalar = st.one_of(
    nonfinite, huge, wrong_type, st.just(0.0), st.just(-1), st.floats(-1e6, -1e-9)
)
any_scalar = st.one_of(finite, positive, numpy_scalars, st.integers(-(10**6), 10**6), bad_scalar)
"""Good and bad scalars mixed: the properties hold for both."""


def vectors(size, elements=finite):
    """A good vector of ``size`` entries, or one spoiled in a single way."""
    good = st.lists(elements, min_size=size, max_size=size).map(np.array)

    def spoil(args):
        vector, index, bad = args
        vector = np.array(vector, dtype=object)
        vector[index % size] = bad
        return vector.tolist()

    return st.one_of(
        good,
        good.map(list),
        st.tuples(good, st.integers(0, 100), st.one_of(nonfinite, huge, wrong_type)).map(spoil),
        st.lists(elements, max_size=2 * size + 1).filter(lambda v: len(v) != size).map(np.array),
        st.just(np.zeros((size, 1))),
        st.just(np.zeros((1, size))),
        st.just(np.array([])),
        st.lists(st.text(max_size=2), min_size=size, max_size=size),
        st.just(np.full(size, True)),
        wrong_type,
    )


anything = st.one_of(
    any_scalar,
    st.text(max_size=8),
    st.lists(any_scalar, max_size=4),
    st.lists(st.lists(any_scalar, max_size=3), max_size=3),
    vectors(3),
    st.sampled_from([KmfParams(), SimulatorConfig(), LinkParams(), {"rate": 1.0}, [[]]]),
)
"""Any value for any field."""


# ---------------------------------------------------------------------------- configurations
GOOD_SECTION = dict(mass=0.6, length=0.2, radius=0.045, k_u=2.4, k_v=2.4, b_u=0.6, b_v=0.6, d=0.03)
OWN_SETTINGS = [
    (SectionParams, GOOD_SECTION),
    (HaptOctParams, {}),
    (TendrilParams, {}),
    (LinkParams, {}),
    (KmfParams, {}),
    (IntegratorParams, {}),
    (KmfConfig, {}),
    (WaveCase, {}),
    (ValidationPoint, {}),
    (DelayStabilityStudy, {}),
    (StaticCase, {}),
    (EstimatorValidation, {}),
    (SectionShape, {}),
    (NamedShape, {}),
    (KinematicsShapes, {}),
    (KmfCase, {}),
    (KmfStudy, {}),
    (Signal, {}),
    (Experiment, {}),
    (PccStepStudy, {}),
    (SlabSettings, {}),
    (SearchStudy, {}),
    (Dof, dict(name="bend", section=0, kind="bend", values_deg=(-90, 0, 90))),
]
"""Parameter and settings dataclasses of this package's library and experiments, with the
arguments that make a valid one."""
TELEOP_PARAMETERS = [
    (ImpedanceParams, {}),
    (SurfaceParams, {}),
    (SlaveControllerParams, {}),
    (TeleopConfig, {}),
    (EstimatorParams, {}),
    (RendererParams, {}),
]
"""The teleoperation loop's parameters (constructors only)."""


def check_field(cls, base, name, value):
    """``cls(**base, name=value)``: a ValueError naming the field (or, for a constraint
    between fields, another field of the class), or a well-formed configuration."""
    fields = [f.name for f in dataclasses.fields(cls)]
    result = outcome(lambda: cls(**{**base, name: value}), name, *fields)
    if not isinstance(result, Rejected):
        well_formed(result)


@pytest.mark.parametrize("cls, base", OWN_SETTINGS, ids=[c.__name__ for c, _ in OWN_SETTINGS])
def test_every_field_of_every_configuration_is_validated(cls, base):
    fields = [f.name for f in dataclasses.fields(cls)]

    @FEW
    @given(st.sampled_from(fields), anything)
    def check(name, value):
        check_field(cls, base, name, value)

    check()


CORPUS = [
    NAN,
    INF,
    -INF,
    -1.0,
    0.0,
    1e-300,
    1e300,
    10**400,
    np.float32(2.0),
    np.int64(2),
    np.float32("nan"),
    "1.0",
    "no",
    "",
    None,
    True,
    False,
    [],
    [1.0],
    [NAN, 0.0, 0.0],
    [[]],
    {},
    np.zeros((2, 2)),
    np.array([]),
    KmfParams(),
]
"""A fixed set of awkward values, tried on every field (deterministic, unlike the examples
above)."""


def corpus_problems(cls, base):
    """Every (field, value) of CORPUS for which ``cls`` neither raises a ValueError naming a field
    nor builds a well-formed configuration."""
    fields = [f.name for f in dataclasses.fields(cls)]
    problems = []
    for name in fields:
        for value in CORPUS:
            try:
                with time_limit():
                    check_field(cls, base, name, value)
            except (AssertionError, pytest.fail.Exception, Exception) as error:
                problems.append(
                    f"{cls.__name__}({name}={value!r:.40}): {type(error).__name__}: "
                    f"{str(error).splitlines()[0][:160]}"
                )
    return problems


@pytest.mark.parametrize("cls, base", OWN_SETTINGS, ids=[c.__name__ for c, _ in OWN_SETTINGS])
def test_every_field_of_every_configuration_rejects_the_corpus_by_name(cls, base):
    assert corpus_problems(cls, base) == []


ELSEWHERE = "validation of a module this suite does not own; see the failing (field, value) list"
TELEOP_XFAIL = {}


@pytest.mark.parametrize(
    "cls, base",
    [
        pytest.param(
            cls,
            base,
            id=cls.__name__,
            marks=pytest.mark.xfail(
                strict=True, reason=f"{ELSEWHERE}: {TELEOP_XFAIL[cls.__name__]}"
            ),
        )
        if cls.__name__ in TELEOP_XFAIL
        else pytest.param(cls, base, id=cls.__name__)
        for cls, base in TELEOP_PARAMETERS
    ],
)
def test_teleoperation_parameters_reject_the_corpus_by_name(cls, base):
    assert corpus_problems(cls, base) == []


@pytest.mark.parametrize(
    "value, accepted",
    [
        (np.float32(26.0), True),
        (np.int64(26), True),
        (np.float64(0.5), True),
        ("26", False),
        (True, False),
        (None, False),
        (np.float32("nan"), False),
        (10**400, False),
    ],
)
def test_numpy_scalars_are_numbers_and_strings_and_bools_are_not(value, accepted):
    result = outcome(lambda: LinkParams(rate=value), "rate")
    assert isinstance(result, Rejected) != accepted
    if not accepted:
        assert "a rate in [1e-06, 1e+07] Hz" in result.message  # the range, not a misleading type
    seeds = outcome(lambda: KmfParams(seed=np.int64(3)), "seed")
    assert seeds.seed == 3
    for bad in (2.5, 3.0, "3", True, -1):
        assert isinstance(outcome(lambda: KmfParams(seed=bad), "seed"), Rejected)


# YAML: Drake's yaml_load_typed assigns the fields after construction; load_config validates.
YAML_VALUES = [
    "nan",
    ".nan",
    ".inf",
    "-.inf",
    "1e400",
    "-1",
    "0",
    "0.0",
    "2.5",
    "no",
    "yes",
    "true",
    "'3'",
    "abc",
    "[]",
    "{}",
    "~",
    "[1, 2]",
    "[.nan, 0, 0]",
    "[[0, 1], [2, .inf]]",
    "1e-320",
    "99999999999999999999999",
    "{rate: .nan}",
    "{seed: -1}",
    "!SweepIntent {theta: .nan}",
    "''",
]
YAML_SCHEMAS = [
    LinkParams,
    KmfParams,
    IntegratorParams,
    KmfConfig,
    DelayStabilityStudy,
    EstimatorValidation,
    KinematicsShapes,
    KmfStudy,
    PccStepStudy,
    SearchStudy,
    TeleopConfig,
]


def yaml_problems(schema, scalar_fields):
    """Every (field, YAML value) for which ``load_config`` neither raises a ValueError naming a
    field nor gives a well-formed configuration; over the scalar (bool, int, float, str) fields
    or over the others (nested configurations, lists, unions)."""
    fields = [f.name for f in dataclasses.fields(schema)]
    problems = []
    for f in dataclasses.fields(schema):
        if (f.type in (bool, int, float, str)) != scalar_fields:
            continue
        for text in YAML_VALUES:
            if scalar_fields and text == "''":
                continue  # see test_load_config_names_the_field_of_an_empty_string
            try:
                result = outcome(
                    lambda: load_config(schema, data=f"{f.name}: {text}\n"), f.name, *fields
                )
                if not isinstance(result, Rejected):
                    well_formed(result)
            except (AssertionError, pytest.fail.Exception, Exception) as error:
                problems.append(
                    f"{f.name}: {text} -> {type(error).__name__}: "
                    f"{str(error).splitlines()[0][:160]}"
                )
    return problems


@pytest.mark.parametrize("schema", YAML_SCHEMAS, ids=[s.__name__ for s in YAML_SCHEMAS])
def test_load_config_of_fuzzed_yaml_scalars_names_the_field_or_gives_a_valid_config(schema):
    default = outcome(lambda: load_config(schema, data=save_config(schema())), schema.__name__)
    assert save_config(default) == save_config(schema())
    assert yaml_problems(schema, scalar_fields=True) == []


CONFIG_IO = (
    "config_io.load_config (Drake's yaml_load_typed): a scalar where a nested configuration or "
    "a list belongs raises AssertionError, or a ValueError that names no field ('float' object "
    "is not iterable)"
)


@pytest.mark.parametrize(
    "schema",
    [s for s in YAML_SCHEMAS if s not in (IntegratorParams, KmfParams)],
    ids=[s.__name__ for s in YAML_SCHEMAS if s not in (IntegratorParams, KmfParams)],
)
def test_load_config_of_mistyped_nested_yaml_names_the_field(schema):
    assert yaml_problems(schema, scalar_fields=False) == []


def test_load_config_names_the_field_of_an_empty_string():
    assert isinstance(outcome(lambda: load_config(LinkParams, data="rate: ''\n"), "rate"), Rejected)


# ---------------------------------------------------------------------------- PccModel
MODELS = [PccModel(OCTARM_CH3, 2), PccModel(OCTARM[:2], 2, extensible=True)]
COORDINATE_METHODS = {
    "full_coordinates": ("q",),
    "segment_transforms": ("q",),
    "backbone_points": ("q",),
    "tip_position": ("q",),
    "section_bends": ("q",),
    "section_arc_lengths": ("q",),
    "tendon_lengths": ("q",),
    "mass_matrix": ("q",),
    "mass_matrix_derivatives": ("q",),
    "gravity_forces": ("q",),
    "elastic_forces": ("q",),
    "potential_energy": ("q",),
    "damping_forces": ("qd",),
    "coriolis_matrix": ("q", "qd"),
    "kinetic_energy": ("q", "qd"),
    "inverse_dynamics": ("q", "qd", "qdd"),
    "forward_dynamics": ("q", "qd", "tau"),
    "static_residual": ("q", "tau"),
}
physical = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([0.0, 1e6, -1e6]))
"""Coordinate values of physical size, and far beyond (1e6 rad or m)."""


@given(st.sampled_from(MODELS), st.sampled_from(sorted(COORDINATE_METHODS)), st.data())
@FUZZ
def test_pcc_model_methods_name_bad_coordinates_or_return_finite_values(model, method, data):
    arguments = {
        name: data.draw(vectors(model.nq, physical), label=name)
        for name in COORDINATE_METHODS[method]
    }
    result = outcome(lambda: getattr(model, method)(*arguments.values()), *arguments)
    if not isinstance(result, Rejected) and method == "mass_matrix":
        assert np.all(np.linalg.eigvalsh(result) > 0)  # symmetric positive definite


@given(st.one_of(st.sampled_from(["newton_euler", "euler_lagrange"]), anything))
@FEW
def test_forward_dynamics_method_is_one_of_two(method):
    model = MODELS[0]
    q = np.zeros(model.nq)
    outcome(lambda: model.forward_dynamics(q, q, q, method=method), "method")


@given(
    st.one_of(
        st.just(OCTARM_CH3),
        st.just(OCTARM),
        st.just(()),
        st.just([OCTARM[0], "section"]),
        st.just(OCTARM[0]),
        st.just("sections"),
        st.just(None),
        st.just(5),
    ),
    st.one_of(
        st.integers(-2, 6),
        st.just(2.5),
        st.just(2.0),
        st.just(10**9),
        st.just(np.int64(3)),
        wrong_type,
    ),
    st.one_of(
        st.booleans(), st.just(np.bool_(False)), st.sampled_from(["no", "yes", 1, 0, None, "False"])
    ),
    st.one_of(st.just((0.0, 0.0, 9.81)), vectors(3)),
)
@FUZZ
def test_pcc_model_constructor_validates_every_argument(sections, segments, extensible, gravity):
    result = outcome(
        lambda: PccModel(sections, segments, extensible, gravity),
        "sections",
        "segments_per_section",
        "extensible",
        "gravity",
    )
    if not isinstance(result, Rejected):
        n = int(segments)
        assert isinstance(extensible, (bool, np.bool_)) and is_integer(segments)
        assert result.nq == len(result.sections) * (2 * n + (1 if extensible else 0))
        assert np.all(np.isfinite(result.gravity))


def test_pcc_model_rejects_the_issue_cases():
    for kwargs, name in [
        ({"segments_per_section": 2.5}, "segments_per_section"),
        ({"segments_per_section": True}, "segments_per_section"),
        ({"extensible": "no"}, "extensible"),
        ({"gravity": ["a", 0, 0]}, "gravity"),
    ]:
        assert isinstance(outcome(lambda: PccModel(OCTARM, **kwargs), name), Rejected)
    model = MODELS[0]
    for q in ([], np.zeros((model.nq, 1)), ["x"] * model.nq, [None] * model.nq):
        assert isinstance(outcome(lambda: model.mass_matrix(q), "q"), Rejected)


# ---------------------------------------------------------------------------- kinematics
SCALAR_FUNCTIONS = {
    "allen_transform": ("u", "v", "s"),
    "jones_transform": ("s", "kappa", "phi"),
    "allen_to_jones": ("u", "v", "s"),
    "jones_to_allen": ("s", "kappa", "phi"),
    "tendon_lengths": ("u", "v", "s", "d"),
    "tendon_jacobian": ("d",),
}
scalar_argument = st.one_of(
    finite,
    positive,
    numpy_scalars,
    st.floats(1e-3, 1.0),
    bad_scalar,
    st.sampled_from([1e200, -1e200, 1e-300]),
)


@given(st.sampled_from(sorted(SCALAR_FUNCTIONS)), st.data())
@FUZZ
def test_kinematics_functions_name_bad_arguments_or_return_finite_values(function, data):
    names = SCALAR_FUNCTIONS[function]
    args = [data.draw(scalar_argument, label=name) for name in names]
    outcome(lambda: getattr(kinematics, function)(*args), *names)


tendon = st.one_of(
    st.floats(0.05, 0.5), st.floats(-1.0, 2.0), st.sampled_from([0.0, 1e300, -1e300])
)


@given(
    vectors(3, tendon),
    st.one_of(st.floats(1e-3, 0.1), bad_scalar),
    st.one_of(st.none(), st.integers(-1, 50), st.just(2.5), st.just(10**12), st.just("3")),
)
@FUZZ
def test_inverse_kinematics_names_impossible_tendon_lengths(l, d, n):
    """Tendon lengths no section has (one far longer than the others asks for a bend beyond 2 pi)
    raise a ValueError naming l; every answer is a section's configuration, and exact."""
    result = outcome(lambda: kinematics.allen_from_tendons(l, d), "l", "d")
    if not isinstance(result, Rejected):
        u, v, s = result
        assert math.hypot(u, v) <= kinematics.MAX_BEND and s > 0
        if d <= 1e3:  # (for d near 1e308, u and v are subnormal: exact only to their precision)
            np.testing.assert_allclose(
                kinematics.tendon_lengths(u, v, s, d),
                np.asarray(l, dtype=float),
                rtol=1e-9,
                atol=1e-9 * max(1.0, float(np.max(np.abs(np.asarray(l, float))))),
            )
    result = outcome(lambda: kinematics.jones_from_tendons(l, d, n), "l", "d", "n")
    if not isinstance(result, Rejected):
        s, kappa, _ = result
        assert s > 0 and 0 <= s * kappa <= kinematics.MAX_BEND * (1 + 1e-12)


def test_inverse_kinematics_of_impossible_lengths_is_an_error_not_a_huge_angle():
    rejected = outcome(lambda: kinematics.allen_from_tendons([0.1, 0.2, 0.3], 0.01), "l")
    assert isinstance(rejected, Rejected) and "no constant-curvature section" in rejected.message
    u, v, s = kinematics.allen_from_tendons(kinematics.tendon_lengths(0.3, -0.2, 0.15, 0.02), 0.02)
    np.testing.assert_allclose([u, v, s], [0.3, -0.2, 0.15], atol=1e-12)


@given(
    st.one_of(
        vectors(3),
        st.lists(vectors(3), max_size=3),
        st.just(np.zeros((0, 3))),
        st.lists(st.lists(st.floats(0.05, 0.3), min_size=3, max_size=3), min_size=1, max_size=3),
    ),
    st.one_of(st.integers(-1, 30), st.just(2.5), st.just(10**9), wrong_type),
)
@FUZZ
def test_chains_and_backbones_validate_their_arguments(q, points):
    outcome(lambda: kinematics.section_transforms(q), "q", "u", "v", "s")
    outcome(
        lambda: kinematics.robot_backbone_points(q, points),
        "q",
        "u",
        "v",
        "s",
        "points_per_section",
    )
    outcome(lambda: kinematics.backbone_points(0.3, 0.1, 0.2, points), "n")
    outcome(lambda: kinematics.block_tendon_jacobian(q), "offsets")


# ---------------------------------------------------------------------------- KMF
def filled_memory(n, rng, size=20):
    memory = KmfMemory(n)
    for _ in range(size):
        tau = rng.uniform(-1, 1, n)
        memory.add(rng.normal(0, 0.01, 3), tau, rng.standard_normal((3, n)) @ tau * 0.01)
    return memory


MEMORY = filled_memory(3, np.random.default_rng(0))
vector3 = vectors(3, st.one_of(st.floats(-0.1, 0.1), st.sampled_from([0.0, 1e6, -1e6, 1e7])))
count = st.one_of(
    st.integers(-3, 40), st.just(2.5), st.just(np.int64(5)), st.just(10**12), wrong_type
)


@given(vector3, vector3, count)
@FUZZ
def test_kmf_memory_predictions_are_finite_or_name_the_argument(position, desired, k):
    result = outcome(
        lambda: MEMORY.predict(position, desired, k), "position", "desired_displacement", "k"
    )
    if not isinstance(result, Rejected):
        assert result.shape == (3,)


@given(
    st.one_of(count, st.just(3)),
    st.one_of(positive, bad_scalar),
    vector3,
    vectors(3),
    vector3,
    st.one_of(st.floats(0.01, 1.0), bad_scalar, st.just(2.0)),
)
@FUZZ
def test_kmf_memory_construction_and_updates_are_validated(
    n, weight_scale, start, primitive, displacement, factor
):
    memory = outcome(lambda: KmfMemory(n, weight_scale), "num_primitives", "weight_scale")
    if isinstance(memory, Rejected):
        return
    assert len(memory) == 0
    added = outcome(
        lambda: memory.add(start, primitive, displacement), "start", "primitive", "displacement"
    )
    assert len(memory) == (0 if isinstance(added, Rejected) else 1)
    outcome(lambda: memory.forget_mispredicting(start, 2, factor), "position", "factor")
    assert np.all((memory.trust > 0) & (memory.trust <= 1))


def test_kmf_memory_issue_cases():
    assert isinstance(
        outcome(lambda: MEMORY.predict(np.zeros(3), [np.nan, 0, 0]), "desired_displacement"),
        Rejected,
    )
    for k in (0, -1, 2.5):
        assert isinstance(
            outcome(lambda: MEMORY.predict(np.zeros(3), np.zeros(3), k), "k"), Rejected
        )
    assert isinstance(outcome(lambda: KmfMemory(0), "num_primitives"), Rejected)
    assert isinstance(outcome(lambda: KmfMemory(True), "num_primitives"), Rejected)


@given(
    st.one_of(st.sampled_from(MAPPINGS), anything),
    st.one_of(st.integers(-2, 12), wrong_type, st.just(2.5)),
)
@FUZZ
def test_mapping_matrix_is_a_selection_or_names_the_argument(mapping, num_sections):
    M = outcome(lambda: mapping_matrix(mapping, num_sections), "mapping", "num_sections")
    if not isinstance(M, Rejected):
        assert M.shape[0] == 3 * num_sections and set(np.unique(M)) <= {0.0, 1.0}
        assert np.all(M.sum(axis=0) >= 1)  # every primitive component moves something


# ---------------------------------------------------------------------------- analysis
radius = st.one_of(
    st.floats(0.0, 3.0), st.sampled_from([1.0, 0.0, 1e300]), nonfinite, st.just(-0.5)
)


@given(
    st.one_of(
        st.lists(st.floats(-1e3, 1e3), max_size=8),
        st.lists(any_scalar, max_size=5),
        wrong_type,
        st.just(np.linspace(0, 1, 6)),
    ),
    st.one_of(st.lists(radius, max_size=8), wrong_type, st.just(np.geomspace(0.5, 2, 6))),
)
@FUZZ
def test_critical_value_is_none_a_value_in_the_sweep_or_names_the_argument(values, rho):
    result = outcome(lambda: critical_value(values, rho), "values", "rho")
    if isinstance(result, Rejected) or result is None:
        return
    values, rho = np.asarray(values, dtype=float), np.asarray(rho, dtype=float)
    assert values.min() <= result <= values.max()
    crossings = np.flatnonzero((rho[:-1] < 1) & (rho[1:] >= 1))
    k = crossings[0] + 1
    assert min(values[k - 1], values[k]) <= result <= max(values[k - 1], values[k])


def test_critical_value_degenerate_inputs_are_errors_and_no_crossing_is_none():
    for values, rho, name in [
        ([], [], "values"),
        ([1.0], [0.5], "values"),
        ([1, 2], [0.5], "rho"),
        ([1, 2, 3], [0.5, np.nan, 2.0], "rho"),
        ([1, 2, 3], [0.5, -1, 2.0], "rho"),
        ([1, np.nan, 3], [0.5, 0.9, 2.0], "values"),
        ([1, 3, 2], [0.5, 0.9, 2.0], "values"),
    ]:
        assert isinstance(outcome(lambda: critical_value(values, rho), name), Rejected), (
            values,
            rho,
        )
    assert critical_value([1, 2, 3], [0.5, 0.6, 0.7]) is None
    assert critical_value([1, 2, 3], [1.5, 1.6, 1.7]) is None
    assert critical_value([1, 2, 3], [0.0, 0.5, 2.0]) == pytest.approx(2.5)
    assert critical_value([1, 2], [0.0, 2.0]) == 2.0  # log interpolation from rho = 0: the far end


# ---------------------------------------------------------------------------- search
DOF = Dof("bend", 0, "bend", (-90, 0, 90))
BAD_SEARCH_ARGUMENTS = {
    "dofs": st.sampled_from(
        [
            [],
            "dofs",
            [1],
            [DOF, DOF],
            [Dof("x", 5, "bend", (0, 1))],
            None,
            DOF,
            [Dof("a", 0, "bend", tuple(range(200))), Dof("b", 1, "bend", tuple(range(200)))],
        ]
    ),
    "goal": st.sampled_from(
        [
            [NAN, 0, 0],
            [0, 0],
            "abc",
            None,
            [0, 0, INF],
            np.zeros((3, 1)),
            [True, 0, 0],
            ["0", 0, 0],
            1.0,
            [],
        ]
    ),
    "goal_radius": st.one_of(
        nonfinite, wrong_type, st.sampled_from([0.0, -1, -1e300, 10**400]), st.floats(-1e6, -1e-9)
    ),
    "obstacles": st.sampled_from([[1], "box", [None], 5]),
    "forbidden_states": st.sampled_from([[2.5], [True], [-1], [10**6], "1", [None], 3]),
    "centre_feature": st.sampled_from(["no", "yes", 1, 0, None, 2.5]),
    "params": st.sampled_from([None, {}, "TENDRIL", OCTARM[0]]),
    "camera": st.sampled_from(["camera", 1, {}]),
    "sweep_steps": st.one_of(st.integers(-5, 0), st.sampled_from([2.5, True, 10**9, "6", None])),
}


@given(st.sampled_from(sorted(BAD_SEARCH_ARGUMENTS)), st.data())
@FUZZ
def test_search_problem_rejects_each_bad_argument_before_rendering(name, data):
    value = data.draw(BAD_SEARCH_ARGUMENTS[name], label=name)
    arguments = dict(dofs=(DOF,), goal=(-0.8, 0.0, 1.0))
    arguments[name] = value
    with time_limit(5.0):  # rejected before any of the (slow) rendering
        result = outcome(lambda: SearchProblem(**arguments), name, "Dof", "values_deg")
    assert isinstance(result, Rejected)


@given(
    st.one_of(
        st.tuples(st.integers(0, 6), st.integers(0, 6), st.integers(1, 4)).map(
            lambda s: np.zeros(s, dtype=np.uint8)
        ),
        st.tuples(st.integers(1, 5), st.integers(1, 5)).map(
            lambda s: np.random.default_rng(s[0]).integers(0, 256, (*s, 3), dtype=np.uint8)
        ),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3).map(
            lambda c: np.array([[c, c]])
        ),
        wrong_type,
        st.just(np.full((2, 2, 3), "a")),
        st.just(np.full((2, 2, 3), 300)),
    ),
    st.one_of(st.integers(0, 255), bad_scalar),
)
@FUZZ
def test_image_features_are_in_the_unit_interval_or_name_the_argument(rgb, goal_min):
    result = outcome(lambda: image_features(rgb, goal_min), "rgb", "goal_min")
    if not isinstance(result, Rejected):
        assert all(0.0 <= x <= 1.0 for x in result)


def test_search_learner_arguments_are_validated():
    from continuum_drake.search import action_probabilities, actor_critic, occupancy

    problem = SearchProblem.planar()
    rng = np.random.default_rng(0)

    @FEW
    @given(
        vectors(problem.num_features),
        st.one_of(vectors(2), st.none()),
        any_scalar,
        any_scalar,
        count,
    )
    def check(theta, states, alpha, gamma, iterations):
        outcome(lambda: action_probabilities(problem, theta, states), "theta", "states")
        outcome(
            lambda: actor_critic(problem, [0, 1], iterations, alpha, 0.3, gamma, rng),
            "alpha",
            "gamma",
            "iterations",
        )
        outcome(lambda: occupancy(problem, np.full((15, 6), 1 / 6), steps=iterations), "steps")

    check()


# ---------------------------------------------------------------------------- a child process
CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    from pydrake.autodiffutils import AutoDiffXd
    from continuum_drake.config_io import load_config
    from continuum_drake.kinematics import allen_from_tendons, allen_transform
    from continuum_drake.kmf import KmfMemory, PrimitiveIntegrator
    from continuum_drake.network import LinkParams, NetworkLink
    from continuum_drake.params import OCTARM, OCTARM_CH3
    from continuum_drake.pcc import MakePccDiagram, PccModel, PccPlant, StepTorques
    from continuum_drake.simulation import run_diagram
    from continuum_drake.teleop import TeleopConfig

    CALLS = {
        "own": [
            lambda: NetworkLink(0),
            lambda: NetworkLink(2.5),
            lambda: NetworkLink(3, LinkParams(), initial=[np.nan, 0, 0]),
            lambda: NetworkLink(3, "params"),
            lambda: PrimitiveIntegrator(OCTARM, "5dof"),
            lambda: StepTorques([np.nan] * 8),
            lambda: PccPlant(PccModel(OCTARM_CH3), time_step=-1.0),
            lambda: PccPlant(PccModel(OCTARM_CH3, extensible="no")),
            lambda: run_diagram(
                MakePccDiagram(
                    PccModel(OCTARM_CH3), StepTorques(np.full(8, 1e300), step_time=0.0)
                ),
                0.5,
            ),
            lambda: allen_transform(AutoDiffXd(np.nan), 0.0, 0.1),
            lambda: allen_from_tendons([AutoDiffXd(0.1), AutoDiffXd(0.2), AutoDiffXd(0.3)], 0.01),
            lambda: KmfMemory(3).predict(np.zeros(3), np.full(3, np.nan)),
            lambda: load_config(TeleopConfig, data="master_to_slave: {rate: .nan}"),
            lambda: load_config(TeleopConfig, data="intent: !SweepIntent {period: 0}"),
            lambda: load_config(TeleopConfig, data="robot: {segments_per_section: 1e400}"),
        ],
        "yaml": [
            lambda: load_config(TeleopConfig, data="duration: [\\n"),
            lambda: load_config(TeleopConfig, data="\\x00\\xff: !Nope {"),
            lambda: load_config(TeleopConfig, data="impedance: 3"),
        ],
    }
    failures = 0
    for i, call in enumerate(CALLS[sys.argv[1]]):
        try:
            call()
            print(f"call {i}: accepted")
        except ValueError:
            pass
        except BaseException as error:  # SystemExit included
            first = str(error).splitlines()[0] if str(error) else ""
            print(f"call {i}: {type(error).__name__}: {first}")
            failures += 1
    print("failures:", failures)
    raise SystemExit(3 if failures else 0)
""")


def run_child(group):
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [
                os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                os.environ.get("PYTHONPATH", ""),
            ]
        ),
    )
    child = subprocess.run(
        [sys.executable, "-c", CHILD, group], capture_output=True, text=True, timeout=120, env=env
    )
    assert child.returncode == 0, (child.returncode, child.stdout, child.stderr[-2000:])
    return child.stdout


def test_nasty_inputs_do_not_kill_a_child_process():
    """Inputs that reach Drake's C++ (system construction, ports, a simulation driven by absurd
    torques, AutoDiffXd NaN): in a child process, so that an abort or a SystemExit is a test
    failure with a message, not the end of the test run. Each must raise a ValueError."""
    output = run_child("own")
    assert "accepted" not in output, output


def test_unparsable_yaml_is_a_value_error():
    run_child("yaml")


HOSTILE_NAMES = ['a" onload="x', "<robot>", "a&b", "", "1abc", "a b", "\u00e9", "x'y", None, 3]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_every_exporter_refuses_a_name_xml_cannot_carry(name):
    """Names reach XML attributes in every exporter: each refuses what it cannot write."""
    from continuum_drake.multibody import to_jones_urdf, to_mjcf, to_urdf
    from continuum_drake.pcc import to_sdf
    from continuum_drake.tendril import tendril_sdf

    model = PccModel(OCTARM_CH3)
    for export in (
        lambda: to_sdf(model, name=name),
        lambda: to_urdf(model, name=name),
        lambda: to_mjcf(model, name=name),
        lambda: to_jones_urdf(OCTARM_CH3, name=name),
        lambda: tendril_sdf(name=name),
    ):
        with pytest.raises(ValueError, match="name must be a non-empty string"):
            export()


def test_booleans_are_no_numbers_and_numpy_scalars_are():
    """The wrong type is refused by name (a bool is no number, a string no count) and numpy
    scalars work wherever Python numbers do."""
    from continuum_drake.haptoct import Bound, ImpedanceParams
    from continuum_drake.network import WaveParams
    from continuum_drake.pcc import PccPlant
    from continuum_drake.robot import RobotConfig

    model = PccModel(OCTARM_CH3)
    for call, name in (
        (lambda: PccPlant(model, time_step=True), "time_step"),
        (lambda: WaveParams(b=True), "b"),
        (lambda: Bound(section=True), "section"),
        (lambda: ImpedanceParams(l_max=[0.2, True, 0.1]), "l_max"),
        (lambda: RobotConfig(segments_per_section=True), "segments_per_section"),
        (lambda: RobotConfig(joint_placement=3), "joint_placement"),
        (lambda: LinkParams(rate=True), "rate"),
    ):
        with pytest.raises(ValueError, match=name):
            call()
    PccPlant(model, time_step=np.float32(0.002))
    WaveParams(b=np.float32(20.0), drift_gain=np.float64(0.5))
    Bound(section=np.int64(1))
    RobotConfig(segments_per_section=np.int64(3))
    LinkParams(rate=np.float32(26.0), seed=np.int64(3))


def _log(scale_t=0.01, scale_q=0.01, scale_tau=1.0):
    model = PccModel(OCTARM_CH3)
    q = np.random.default_rng(0).normal(size=(60, model.nq)) * scale_q
    return model, np.arange(60) * scale_t, q, q * scale_tau


def _tendril_env(**kwargs):
    from continuum_drake.search.env import TendrilSearchEnv

    return TendrilSearchEnv(SearchProblem.planar(), **kwargs)


def _rod(name):
    from continuum_drake import rod_theory

    return getattr(rod_theory, name)


TINY, HUGE = 1e-300, 1e300
EXTREME_CASES = {
    # identification
    "log interval tiny": (lambda: identify(*_log(scale_t=TINY)), "times"),
    "log interval huge": (lambda: identify(*_log(scale_t=HUGE)), "times"),
    "log q huge": (lambda: identify(*_log(scale_q=HUGE)), "q"),
    "log tau huge": (lambda: identify(*_log(scale_tau=HUGE)), "tau"),
    # rod theory
    "rod radius huge": (lambda: _rod("rod_section")(1.0, HUGE, 1e9, 1000.0), "radius"),
    "rod radius tiny": (lambda: _rod("rod_section")(1.0, TINY, 1e9, 1000.0), "radius"),
    "beam length huge": (lambda: _rod("cantilever_frequencies")(1.0, 1.0, HUGE), "length"),
    "beam length tiny": (lambda: _rod("cantilever_frequencies")(1.0, 1.0, TINY), "length"),
    "beam EI tiny": (lambda: _rod("cantilever_frequencies")(TINY, 1.0, 1.0), "EI"),
    "stiffness of EI huge": (lambda: _rod("bending_stiffness")(HUGE, 1.0), "EI"),
    "elastica steps": (lambda: _rod("elastica_cantilever")(1.0, 1.0, steps=10**9), "steps"),
    "elastica nodes": (lambda: _rod("elastica_cantilever")(1.0, 1.0, nodes=10**9), "nodes"),
    "elastica tolerance": (
        lambda: _rod("elastica_cantilever")(1.0, 1.0, tolerance=TINY),
        "tolerance",
    ),
    "elastica force huge": (
        lambda: _rod("elastica_cantilever")(1.0, 1.0, tip_force=(HUGE, 0, 0)),
        "tip_force",
    ),
    "pcc statics steps": (
        lambda: _rod("pcc_static_shape")(PccModel(OCTARM_CH3), steps=10**9),
        "steps",
    ),
    "pcc statics force huge": (
        lambda: _rod("pcc_static_shape")(PccModel(OCTARM_CH3), tip_force=(HUGE, 0, 0)),
        "tip_force",
    ),
    # the gym environment and its learner
    "env max_steps huge": (lambda: _tendril_env(max_steps=HUGE), "max_steps"),
    "env max_steps bool": (lambda: _tendril_env(max_steps=True), "max_steps"),
    "learner alpha huge": (lambda: _learn(alpha=HUGE), "alpha"),
    "learner gamma huge": (lambda: _learn(gamma=HUGE), "gamma"),
    "learner episodes huge": (lambda: _learn(episodes=10**12), "episodes"),
    "learner steps huge": (lambda: _learn(steps=10**12), "steps"),
    "evaluation repeats huge": (lambda: _reach(repeats=10**12), "repeats"),
    # simulation and planning (tests/test_simulation.py and tests/test_planning.py go further)
    "simulator step tiny": (lambda: _simulate(max_step_size=TINY), "max_step_size"),
    "simulator rate tiny": (lambda: _simulate(target_realtime_rate=TINY), "target_realtime_rate"),
    "planner edge step tiny": (lambda: _planner(edge_step=TINY), "edge_step"),
    "planner time limit huge": (lambda: _planner(time_limit=HUGE), "time_limit"),
}


def identify(model, times, q, tau):
    from continuum_drake.identification import identify_section_parameters

    result = identify_section_parameters(model, times, q, tau)
    return [list(fit.values.values()) for fit in result.sections]


def _learn(**kwargs):
    from continuum_drake.search.env import linear_q_learning

    return linear_q_learning(_tendril_env(), **{"episodes": 2, **kwargs}).weights


def _reach(**kwargs):
    from continuum_drake.search.env import goal_reach_steps

    steps = goal_reach_steps(_tendril_env(), lambda obs: 0, **kwargs)
    return steps[np.isfinite(steps)]


def _simulate(**fields):
    from continuum_drake.simulation import check_simulator_config

    check_simulator_config(SimulatorConfig(**fields), 1.0)
    return 0.0


def _planner(**fields):
    from continuum_drake.planning import PlannerConfig

    PlannerConfig(**fields)
    return 0.0


@pytest.mark.parametrize("case", sorted(EXTREME_CASES))
def test_tiny_and_huge_finite_values_are_refused_by_name(case):
    """The fuzz set's tiny-or-huge class in identification, rod theory, the gym environment,
    simulation and planning: each ends in a ValueError naming the argument, within the time
    limit, never a hang, an overflow, a division by zero or a Drake error."""
    pytest.importorskip("gymnasium")
    call, name = EXTREME_CASES[case]
    assert isinstance(outcome(call, name), Rejected)


def test_a_result_file_nested_too_deep_is_incomplete_in_the_report(tmp_path):
    """A hand-made or hostile result file nested beyond json's recursion limit makes its row
    "not run (incomplete ...)", as any unreadable file does, not a RecursionError."""
    from continuum_drake.tools.report import evaluate

    (tmp_path / "teleoperation").mkdir()
    (tmp_path / "teleoperation" / "max_length_summary.json").write_text(
        "[" * 200_000 + "]" * 200_000
    )
    with time_limit():
        rows = evaluate(str(tmp_path))
    assert rows[0].text.startswith("not run (incomplete: RecursionError")


TIME_OR_RATE = re.compile(r"period|rate|step|interval|duration|timeout|_time$|^time|radius")
"""Field names of the quantities whose tiny or huge values hang a run or overflow: periods,
rates, step sizes, intervals, durations, timeouts, time constants and radii."""


def _time_and_rate_fields():
    from continuum_drake.experiments.distributed import DistributedConfig

    for cls, base in [*OWN_SETTINGS, *TELEOP_PARAMETERS, (DistributedConfig, {})]:
        example = cls(**base)
        for f in dataclasses.fields(cls):
            value = getattr(example, f.name)
            if TIME_OR_RATE.search(f.name) and isinstance(value, float):
                yield pytest.param(cls, base, f.name, id=f"{cls.__name__}.{f.name}")


@pytest.mark.parametrize("cls, base, name", list(_time_and_rate_fields()))
def test_every_period_rate_step_and_radius_refuses_tiny_and_huge_values_by_name(cls, base, name):
    """``validation.TIME_RANGE``, ``RATE_RANGE`` and ``LENGTH_RANGE`` (or a tighter range) at the
    field itself: 1e-300 and 1e300 are refused, naming it, before any run can hang on them."""
    for value in (1e-300, 1e300):
        assert isinstance(outcome(lambda: cls(**{**base, name: value}), name), Rejected), value
