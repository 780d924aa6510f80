"""The machine and the numerical stack a benchmark ran on, for its first lines.

The learning closed-loop trials are chaotic: a last-bit difference early in a trial grows into
another plan sequence, so a trial's time may differ from one machine to another while the
statistics agree within the trials' spread (eight motors: 1.89x / 1.72x the bound on one machine,
1.99x / 1.66x on another, the same code; which part of the machine makes the difference is not
known: docs/control.md, Benchmark).  A figure is quoted with the line this prints.
Imported as ``machine`` (bench/ is first on sys.path).
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import read_regular_file

PACKAGES = ("numpy", "scipy", "numba")
CPUINFO = "/proc/cpuinfo"
MAX_CPUINFO_BYTES = 1 << 20  # a few kB per core; read no more


def cpu_model() -> str:
    """The CPU's model name (Linux), else the platform's machine type."""
    try:
        text = read_regular_file(CPUINFO, "cpuinfo", MAX_CPUINFO_BYTES).decode("utf-8", errors="replace")
    except TugwarInputError:  # not Linux, not a regular file, or too large
        text = ""
    for line in text.splitlines():
        if line.startswith("model name") and ":" in line:
            return line.split(":", 1)[1].strip()
    return platform.machine() or "unknown CPU"


def vector_features() -> str:
    """The widest of numpy's runtime-dispatched vector extensions the CPU has (x86, or ASIMD on Arm), or ''."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features  # numpy >= 2
    except ImportError:
        return ""
    for name in ("AVX512F", "AVX2", "SSE42", "ASIMD"):
        if features.get(name):
            return name
    return ""


def describe() -> str:
    """One line: the package versions, the CPU, its vector extension and core count."""
    versions = []
    for name in PACKAGES:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name} not installed")
    vector = vector_features()
    cores = os.cpu_count() or 0
    return f"machine: {', '.join(versions)}; {cpu_model()}{f' ({vector})' if vector else ''}, {cores} cores"
