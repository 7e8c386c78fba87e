"""A rosbag2 recording of every run a script simulates (``--bag DIR`` on the ``diagrams/``
scripts, docs/data.md): ``recording_runs(DIR)`` makes each run built inside it record into its
own folder ``DIR/<label>``; the builders call ``AddRunRecorder`` (nothing when no recording is
asked for) and ``closing_recorders`` finishes the bags when the run ends.

The folder is passed in the environment variable ``BAG_ROOT_VARIABLE``, so the runs of an
executor's worker processes (``executors.make_executor``) record as well."""

import contextlib
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import replace
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort

from continuum_drake.data.recorder import (
    RecordingConfig,
    RosRecorder,
    Signal,
    named_signal,
    robot_joint_state,
    robot_tf,
)
from continuum_drake.data.writer import close_all
from continuum_drake.pcc import PccModel
from continuum_drake.validation import require_instance

BAG_ROOT_VARIABLE = "CONTINUUM_DRAKE_BAG"
"""The environment variable ``recording_runs`` sets: the folder of the runs' bags."""


@contextlib.contextmanager
def recording_runs(directory: Optional[str]) -> Iterator[Optional[str]]:
    """Inside the block every run whose builder calls ``AddRunRecorder`` records a bag in
    ``directory``/<label> (created by the first run; None: no recording, the block runs as is).
    Yields the folder's absolute path (or None)."""
    if directory is None:
        yield None
        return
    require_instance("directory", directory, str)
    if not directory:
        raise ValueError("directory must name the folder of the runs' bags (or be None)")
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise ValueError(f"directory {directory!r} is a file, not a folder")
    root = os.path.abspath(directory)  # made by the first run that records
    previous = os.environ.get(BAG_ROOT_VARIABLE)
    os.environ[BAG_ROOT_VARIABLE] = root
    try:
        yield root
    finally:
        if previous is None:
            os.environ.pop(BAG_ROOT_VARIABLE, None)
        else:
            os.environ[BAG_ROOT_VARIABLE] = previous


def run_recording(label: str) -> Optional[RecordingConfig]:
    """The ``RecordingConfig`` of the run ``label`` inside ``recording_runs`` (None outside
    it): a new folder ``<root>/<label>``, or ``<label>-2``, ``-3``, ... when that exists (the
    name is reserved atomically, so parallel workers never share one)."""
    require_instance("label", label, str)
    root = os.environ.get(BAG_ROOT_VARIABLE)
    if not root:
        return None
    name = re.sub(r"[^A-Za-z0-9_.=-]+", "_", label).strip("._") or "run"
    for k in range(1, 100_000):
        path = os.path.join(root, name if k == 1 else f"{name}-{k}")
        try:
            os.makedirs(path)
        except FileExistsError:
            continue
        return RecordingConfig(path, stamp_origin="zero")
    raise RuntimeError(f"no free bag folder for run {label!r} in {root}")


def _run_signals(
    model: PccModel, sizes: Mapping[str, int], units: Optional[Mapping[str, Sequence[str]]]
) -> list[Signal]:
    """The ``Signal``s of ``AddRunRecorder`` (inputs "state" and each of ``sizes``), checked
    before any folder is reserved."""
    units = dict(units or {})
    unknown = set(units) - set(sizes)
    if unknown:
        raise ValueError(f"units name {sorted(unknown)}, which are not recorded ports")
    signals: list[Signal] = [
        robot_joint_state("/joint_states", model, "state"),
        robot_tf(model, "state"),
    ]
    for name, size in sorted(sizes.items()):
        unit_list = list(units.get(name, [""] * size))
        if len(unit_list) != size:
            raise ValueError(f"units[{name!r}] has {len(unit_list)} entries, the port {size}")
        names = [f"{name}[{k}]" for k in range(size)]
        signals.append(named_signal(f"/signals/{name}", name, names, unit_list))
    return signals


def _run_recorder(config: RecordingConfig, label: str, model: PccModel, signals) -> RosRecorder:
    from continuum_drake.multibody import to_urdf

    return RosRecorder(config, signals, to_urdf(model), {"run": label})


def AddRunRecorder(
    builder: DiagramBuilder,
    label: str,
    model: PccModel,
    state: OutputPort,
    ports: Optional[Mapping[str, OutputPort]] = None,
    units: Optional[Mapping[str, Sequence[str]]] = None,
) -> Optional[RosRecorder]:
    """Inside ``recording_runs``: add a ``RosRecorder`` of the run ``label`` to ``builder``:
    the robot's joints (/joint_states) and frames (/tf) from ``state`` ([q; qd] of ``model``),
    its URDF on /robot_description, and each of ``ports`` (name -> OutputPort) as
    /signals/<name> (``named_signal``, entries ``<name>[k]``, units ``units[name]`` when
    given). Outside it: nothing, returns None. ``closing_recorders`` (and ``run_diagram``)
    finish the bag."""
    if os.environ.get(BAG_ROOT_VARIABLE) is None:
        return None
    ports = dict(ports or {})
    signals = _run_signals(model, {name: port.size() for name, port in ports.items()}, units)
    config = run_recording(label)
    recorder = builder.AddNamedSystem("bag_recorder", _run_recorder(config, label, model, signals))
    try:
        builder.Connect(state, recorder.GetInputPort("state"))
        for name, port in ports.items():
            builder.Connect(port, recorder.GetInputPort(name))
    except BaseException:
        recorder.close()
        raise
    return recorder


def record_trajectory(
    label: str,
    model: PccModel,
    times: ArrayLike,
    states: ArrayLike,
    signals: Optional[Mapping[str, ArrayLike]] = None,
    units: Optional[Mapping[str, Sequence[str]]] = None,
) -> Optional[str]:
    """Inside ``recording_runs``: the bag of a run already computed (a dense-output run, whose
    integrator a periodic publish would stop): the states [q; qd] (T, 2 nq) of ``model`` at
    ``times`` (T,) [s, finite, non-decreasing], and each of ``signals`` (name -> (T, n) or (T,)
    samples), at most at the recording's rate, as ``AddRunRecorder`` records them. Returns the
    bag's folder (None outside ``recording_runs``)."""
    if os.environ.get(BAG_ROOT_VARIABLE) is None:
        return None
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
        raise ValueError("times must be a finite, non-decreasing vector [s]")
    states = np.asarray(states, dtype=float)
    columns = {
        name: np.asarray(v, dtype=float).reshape(len(np.asarray(v)), -1)
        for name, v in (signals or {}).items()
    }
    for name, values in {"states": states, **columns}.items():
        if len(values) != len(times):
            raise ValueError(f"{name} has {len(values)} rows, times {len(times)}")
    if states.ndim != 2 or states.shape[1] != 2 * model.nq:
        raise ValueError(f"states must have shape (T, {2 * model.nq}), got {states.shape}")
    run_signals = _run_signals(model, {name: v.shape[1] for name, v in columns.items()}, units)
    config = replace(run_recording(label), writer="inline")  # no loop to spare: write here
    recorder = _run_recorder(config, label, model, run_signals)
    try:
        last = -np.inf
        for k, t in enumerate(times):
            if t < last + 1.0 / config.rate - 1e-9:
                continue
            last = t
            values = {"state": states[k], **{name: v[k] for name, v in columns.items()}}
            recorder.write_sample(float(t), values)
    finally:
        recorder.close()
    return config.directory


def recorders_of(diagram: Diagram) -> list[RosRecorder]:
    """The ``RosRecorder``s in ``diagram`` and its sub-diagrams."""
    found = []
    for system in diagram.GetSystems():
        if isinstance(system, RosRecorder):
            found.append(system)
        elif isinstance(system, Diagram):
            found += recorders_of(system)
    return found


@contextlib.contextmanager
def closing_recorders(diagram: Diagram) -> Iterator[list[RosRecorder]]:
    """Finish every ``RosRecorder`` of ``diagram`` when the block ends, however it ends (an
    error or Ctrl-C still leaves a complete bag). Yields them."""
    recorders = recorders_of(diagram)
    try:
        yield recorders
    finally:
        close_all(recorders)


__all__ = [
    "BAG_ROOT_VARIABLE",
    "AddRunRecorder",
    "closing_recorders",
    "recorders_of",
    "record_trajectory",
    "recording_runs",
    "run_recording",
]
