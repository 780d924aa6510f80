"""Writing tables as CSV or JSON, to stdout or a file."""

from __future__ import annotations

import csv
import io
import json
import os
import sys
from pathlib import Path

import numpy as np

from tugwar_ros.errors import TugwarInputError


def csv_text(header: list[str], columns: list) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in zip(*[np.asarray(column).tolist() for column in columns]):
        writer.writerow([f"{value:.10g}" if isinstance(value, float) else value for value in row])
    return buffer.getvalue()


def json_text(data) -> str:
    def default(value):
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(type(value).__name__)

    try:
        return json.dumps(data, default=default, indent=1, allow_nan=False) + "\n"
    except ValueError:  # NaN or infinity: JSON has no spelling for them
        raise TugwarInputError("the result holds NaN or infinite values, which JSON cannot carry; allowed: "
                               "inputs where the model gives finite values (or --format csv)") from None


def check_output(path, option: str, suffixes=None) -> None:
    """Refuse, before any work, an output path that is a directory, a device, or has a suffix no
    writer knows (``--plot x.nosuchext``); one line naming the option."""
    if not path:
        return
    path = Path(path)
    if path.is_dir():
        raise TugwarInputError(f"{option} {path}: is a directory; allowed: a file path")
    if path.exists() and not path.is_file():
        raise TugwarInputError(f"{option} {path}: is not a regular file; allowed: a file path")
    folder = path.absolute().parent  # the writers create missing folders: the nearest existing one must take them
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise TugwarInputError(f"{option} {path}: cannot write into {folder} (not a writable directory); "
                               "allowed: a file path in a writable directory")
    if suffixes is not None and path.suffix.lower().lstrip(".") not in suffixes:
        raise TugwarInputError(f"{option} {path}: unknown file type {path.suffix or '(none)'!r}; allowed: "
                               f"{', '.join('.' + suffix for suffix in sorted(suffixes))}")


def plot_suffixes() -> set:
    """The image types matplotlib writes (png, pdf, svg, ...)."""
    from matplotlib.figure import Figure

    return set(Figure().canvas.get_supported_filetypes())


def check_outputs(args) -> None:
    """``--out``, ``--json`` and ``--plot`` of a command, checked before it computes anything."""
    for option in ("out", "json"):
        check_output(getattr(args, option, None), f"--{option}")
    if getattr(args, "plot", None):
        check_output(args.plot, "--plot", plot_suffixes())


def emit(text: str, path: str | None = None) -> None:
    """``text`` to stdout, or to the file ``path``; a failed write is one line (disk full, no permission)."""
    if not path:
        sys.stdout.write(text)
        return
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as error:
        raise TugwarInputError(f"cannot write {path}: {error.strerror or error}") from None
