"""The machine and the numerical stack a benchmark ran on, for its first lines.

The closed-loop trials are chaotic: an ulp's difference early in a trial (numba compiles the
coupled kernel for the host CPU, and FMA or vector width change the rounding; numpy dispatches its
own loops by CPU feature) grows into another plan sequence, so a trial's time may differ from one
machine to another while its statistics agree within the trials' spread.  A figure is quoted with
the line this prints.  Imported as ``machine`` (bench/ is first on sys.path).
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

PACKAGES = ("numpy", "scipy", "numba")
CPUINFO = "/proc/cpuinfo"
MAX_CPUINFO_BYTES = 1 << 20  # a few kB per core; read no more


def cpu_model() -> str:
    """The CPU's model name (Linux), else the platform's machine type."""
    try:
        if os.path.isfile(CPUINFO):
            with open(CPUINFO, encoding="utf-8", errors="replace") as stream:
                for line in stream.read(MAX_CPUINFO_BYTES).splitlines():
                    if line.startswith("model name") and ":" in line:
                        return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine() or "unknown CPU"


def vector_features() -> str:
    """The widest of numpy's runtime-dispatched vector extensions the CPU has (x86), or ''."""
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
