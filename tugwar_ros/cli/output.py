"""Writing tables as CSV or JSON, to stdout or a file."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np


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

    return json.dumps(data, default=default, indent=1, allow_nan=False) + "\n"


def emit(text: str, path: str | None = None) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
