"""Writing result files atomically: a crash or a Ctrl-C never leaves a partial file."""

import os
import tempfile
from typing import TYPE_CHECKING, Any, Union

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PathLike = Union[str, os.PathLike]
"""A file path: a string or a path object."""


def write_text_atomic(path: PathLike, text: str) -> None:
    """Write text to path via a temporary file and rename, so a crash leaves no partial file."""
    _write_atomic(path, text, "w")


def write_bytes_atomic(path: PathLike, data: bytes) -> None:
    """``write_text_atomic`` for bytes."""
    _write_atomic(path, data, "wb")


def _write_atomic(path, content, mode):
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp_", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, mode) as f:
            f.write(content)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def save_figure_atomic(fig: "Figure", path: PathLike, **kwargs: Any) -> None:
    """fig.savefig to path through a temporary file in the same directory."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    _, ext = os.path.splitext(path)
    # A unique temporary name with the file's extension (savefig picks the format from it),
    # removed if saving fails: a failed figure leaves nothing behind.
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp_", suffix=ext)
    os.close(fd)
    try:
        fig.savefig(tmp, **kwargs)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
