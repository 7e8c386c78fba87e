"""Where the search problem's endoscope images are rendered: in this process or in a worker
process (``render_place``, ``render_in_worker``).

Rendering makes an OpenGL context. On a headless Linux machine that is Mesa's EGL, which loads
the system's LLVM; torch's ``triton`` brings an LLVM of its own, and the two in one process
crash it (a segmentation fault in the first PPO update). So where ``triton`` is installed the
images are rendered by a worker process (``_WORKER``) that builds the same
scene, and the caller's process never makes a context, whatever it imports and in which order.
"""

import importlib.util
import pickle
import subprocess
import sys
from collections.abc import Sequence

import numpy as np

RENDER_PLACES = ("auto", "process", "here")
"""Where a ``SearchProblem`` renders (``render_in``): "here" (this process), "process" (a
worker process) or "auto" (a worker where ``triton`` is installed, else here)."""

WORKER_TIMEOUT = 600.0
"""Longest a worker may take [s] (the spatial problem's 135 views take a few seconds)."""


def render_place(where: str) -> str:
    """``where`` resolved to "here" or "process" (ValueError naming ``render_in`` for another
    name)."""
    from continuum_drake.validation import require_choice

    require_choice("render_in", where, RENDER_PLACES)
    if where == "auto":
        return "process" if importlib.util.find_spec("triton") is not None else "here"
    return where


def render_in_worker(scene_args: dict, qs: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The (H, W, 3) uint8 colour image from the tip camera at each joint-angle vector of
    ``qs`` [rad], in ``TendrilScene(**scene_args)`` built and rendered by a worker process.
    The worker's failure raises RuntimeError with its error output."""
    qs = np.asarray(qs, dtype=float)
    try:
        done = subprocess.run(
            [sys.executable, "-c", _WORKER],
            input=pickle.dumps((scene_args, qs)),
            capture_output=True,
            timeout=WORKER_TIMEOUT,
            check=False,
        )
    except subprocess.TimeoutExpired as error:
        raise RuntimeError(
            f"the rendering worker took longer than {WORKER_TIMEOUT:g} s for {len(qs)} views"
        ) from error
    if done.returncode != 0:
        raise RuntimeError(
            f"the rendering worker failed (exit {done.returncode}): "
            f"{done.stderr.decode(errors='replace')[-2000:]}"
        )
    try:
        return list(pickle.loads(done.stdout))
    except Exception as error:  # a worker whose output is not the images
        raise RuntimeError(f"the rendering worker's output is unreadable: {error}") from error


_WORKER = (
    "import os, sys\n"
    "output = os.fdopen(os.dup(1), 'wb')\n"
    "os.dup2(2, 1)  # from here on, whatever a library prints goes to standard error\n"
    "from continuum_drake.search.views import _worker\n"
    "_worker(output)\n"
)
"""The worker process's program: standard output is kept for the images before anything is
imported."""


def _worker(output) -> None:
    """The worker's side: (scene arguments, qs) pickled on standard input, the images pickled
    on ``output`` (the original standard output)."""
    from continuum_drake.tendril import TendrilScene

    scene_args, qs = pickle.load(sys.stdin.buffer)
    scene = TendrilScene(**scene_args)
    output.write(pickle.dumps([scene.render(q)[0] for q in qs]))
    output.flush()
