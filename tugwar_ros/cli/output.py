"""Writing tables as CSV or JSON, to stdout or a file."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import checked_path, output_file_problem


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


EMPTY_PATH = "an empty path; allowed: a path (or leave the option out for its default)"


def check_output(path, option: str, suffixes=None) -> None:
    """Refuse, before any work, an output path that is empty, a directory, a device, a shipped file
    of the package, in a folder that takes no new file, or has a suffix no writer knows
    (``--plot x.nosuchext``); one line naming the option.  None: the option was not given."""
    if path is None:
        return
    if path == "":
        raise TugwarInputError(f"{option} '': {EMPTY_PATH}")
    checked_path(path, option)  # a NUL byte, a name longer than the file system takes
    path = Path(path)  # as the writers take it (no ~ expansion)
    problem = output_file_problem(path)  # the writers create missing folders: the nearest existing one must take them
    if problem:
        raise TugwarInputError(f"{option} {path}: {problem}")
    check_not_shipped(path, option)
    if suffixes is not None and path.suffix.lower().lstrip(".") not in suffixes:
        raise TugwarInputError(f"{option} {path}: unknown file type {path.suffix or '(none)'!r}; allowed: "
                               f"{', '.join('.' + suffix for suffix in sorted(suffixes))}")


def check_not_shipped(path, option: str) -> None:
    """Refuse an output under the package's shipped config/ or launch/ directory (a tracked file of
    the checkout, or the installed share/tugwar_ros)."""
    from tugwar_ros.io.paths import shipped_directory_of

    directory = shipped_directory_of(path)
    if directory is not None:
        raise TugwarInputError(f"{option} {path}: is under the package's shipped {directory}; allowed: a path "
                               "outside the package's config/ and launch/ directories")


def check_output_directory(path, option: str) -> None:
    """Refuse, before any work, an output directory that is empty, an existing non-directory, a shipped
    directory of the package, or one that would not take a new file (tried for real in it, or in its
    nearest existing parent when it is to be created)."""
    if path is None:
        return
    if path == "":
        raise TugwarInputError(f"{option} '': an empty path; allowed: a directory path")
    checked_path(path, option)
    directory = Path(path)
    allowed = "allowed: a directory (created if missing)"
    if directory.exists() and not directory.is_dir():
        raise TugwarInputError(f"{option} {path}: exists and is not a directory; {allowed}")
    problem = output_file_problem(directory / ".tugwar-output")
    if problem:
        where = problem.split(";", 1)[0]
        raise TugwarInputError(f"{option} {path}: {where}; allowed: a directory that can be written in "
                               "(created if missing)")
    check_not_shipped(directory / ".tugwar-output", option)


def plot_suffixes() -> set:
    """The image types matplotlib writes (png, pdf, svg, ...)."""
    from matplotlib.figure import Figure

    return set(Figure().canvas.get_supported_filetypes())


def check_outputs(args) -> None:
    """``--out``, ``--json`` and ``--plot`` of a command, checked before it computes anything: each
    a writable file path, and no two of them one file."""
    for option in ("out", "json"):
        check_output(getattr(args, option, None), f"--{option}")
    if getattr(args, "plot", None) is not None:
        check_output(args.plot, "--plot", plot_suffixes())
    check_distinct_files([(f"--{option}", getattr(args, option, None)) for option in ("out", "json", "plot")])


def file_identity(path) -> tuple:
    """What makes two paths one file: the device and inode of an existing file (hard links and
    symbolic links too), else the absolute path with its links resolved."""
    path = Path(path).expanduser()
    try:
        status = path.stat()
        return ("inode", status.st_dev, status.st_ino)
    except (OSError, ValueError):
        pass
    try:
        return ("path", str(path.resolve(strict=False)))
    except (OSError, RuntimeError, ValueError):  # a loop of links, a name the system refuses
        return ("path", str(path.absolute()))


def check_distinct_files(outputs, inputs=(), may_replace=()) -> None:
    """Refuse, before any work, two options that name one file: an output written over another
    output, or over an input the run reads.  ``outputs`` and ``inputs`` are (option, path or None)
    pairs; ``may_replace`` holds (output option, input option) pairs allowed to be one file (a file
    read at the start and replaced whole at the end)."""
    named = [(option, path, False) for option, path in outputs if path]
    named += [(option, path, True) for option, path in inputs if path]
    seen = {}
    for option, path, is_input in named:
        identity = file_identity(path)
        if identity in seen:
            other, other_is_input = seen[identity]
            if not (other_is_input and is_input) and (option, other) not in may_replace \
                    and (other, option) not in may_replace:
                raise TugwarInputError(f"{other} and {option} name the same file {path}; allowed: a file of its "
                                       "own for each output, none of them a file the run reads")
        else:
            seen[identity] = (option, is_input)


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
