"""The coupled model's kernel compiled ahead of time, so that a process loads it without numba.

numba's on-disk cache (``cache=True`` in :mod:`coupled_kernel`) saves the compiling, not the
loading: a warm process still imports numba (0.5 s) and loads the cached code through LLVM
(0.5 s more), about 1.1 s over the decoupled model's start-up for a 3 ms answer.  Built ahead
(``python -m tugwar_ros.model.kernel_ahead``, which scripts/bootstrap.sh runs once), ``advance`` is
an extension module of its own (numba's ``pycc``) that imports in a millisecond and needs neither
numba nor LLVM at run time.  It is the same code: the functions of :mod:`coupled_kernel`, built for
this machine's CPU, and every operation per slot without fast-math, so its results are the JIT's
bytes (``test_the_kernel_built_ahead_gives_the_jit_bytes``).

The build sits in ``model/__pycache__`` (as numba's cache does) with a stamp of what it was built
from: the kernel's source, numba's version and the CPU.  A build whose stamp does not match is not
used; :func:`kernel` then falls back to the JIT, which compiles (said on stderr) or loads its cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import importlib.util
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "coupled_kernel.py"
BUILD_DIR = HERE / "__pycache__"
MODULE = "_coupled_kernel_aot"
STAMP = BUILD_DIR / f"{MODULE}.stamp"
# advance's arguments (coupled.Batch.advance passes C-contiguous float64 and int64 arrays)
SIGNATURE = ("void(f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], i8[::1], f8[::1], f8[::1], f8[::1], f8[::1], "
             "f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, :, ::1], f8[:, ::1], f8[:, ::1], f8[::1], i8[::1], i8)")


def cpu_fingerprint() -> str:
    """What the build's instructions depend on: the machine and (Linux) the CPU's feature flags."""
    flags = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = line.split(":", 1)[1].strip()
                break
    return f"{platform.machine()} {hashlib.sha256(flags.encode()).hexdigest()[:16]}"


def stamp() -> str:
    """What a build ahead must have been made from to be used: source, numba, CPU, Python."""
    try:
        numba_version = importlib.metadata.version("numba")
    except importlib.metadata.PackageNotFoundError:
        numba_version = "none"
    source = hashlib.sha256(SOURCE.read_bytes()).hexdigest()
    return f"{source} numba {numba_version} {cpu_fingerprint()} {sys.implementation.cache_tag}\n"


def built_module_path() -> Path | None:
    candidates = sorted(BUILD_DIR.glob(f"{MODULE}.*.so")) + sorted(BUILD_DIR.glob(f"{MODULE}.*.pyd"))
    return candidates[0] if candidates else None


def load_ahead():
    """The ``advance`` built ahead, or None (not built, or built from something else)."""
    path = built_module_path()
    try:
        if path is None or STAMP.read_text() != stamp():
            return None
    except OSError:
        return None
    spec = importlib.util.spec_from_file_location(MODULE, path)
    try:  # an extension module is loaded (dlopen) by module_from_spec
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError:
        return None
    return module.advance


_loaded: list = []


def kernel():
    """(advance, first_use): the build ahead with nothing to guard, else numba's JIT and its
    :data:`~tugwar_ros.model.coupled_kernel.first_use`.  Decided once per process."""
    if not _loaded:
        advance = load_ahead()
        if advance is not None:
            _loaded.append((advance, contextlib.nullcontext))
        else:
            from tugwar_ros.model import coupled_kernel

            _loaded.append((coupled_kernel.advance, coupled_kernel.first_use))
    return _loaded[0]


def build(output_dir: Path = BUILD_DIR) -> Path:
    """Compile ``advance`` ahead into ``output_dir`` and write its stamp; the module's path."""
    from numba.pycc import CC

    from tugwar_ros.model import coupled_kernel

    output_dir.mkdir(parents=True, exist_ok=True)
    compiler = CC(MODULE)
    compiler.output_dir = str(output_dir)
    compiler.target_cpu = "host"  # the JIT's target: the same vector code
    compiler.verbose = False
    compiler.export("advance", SIGNATURE)(coupled_kernel.advance.py_func)
    (output_dir / STAMP.name).unlink(missing_ok=True)
    compiler.compile()
    (output_dir / STAMP.name).write_text(stamp())
    return next(output_dir.glob(f"{MODULE}.*.so"), None) or next(output_dir.glob(f"{MODULE}.*.pyd"))


FAILED = BUILD_DIR / f"{MODULE}.failed"  # the stamp of a build that failed: not tried again for it


def main(argv=None) -> int:
    """``python -m tugwar_ros.model.kernel_ahead [--if-needed]``: build (with ``--if-needed`` only
    when no usable build is there and none failed for this stamp: what scripts/bootstrap.sh runs)."""
    argv = sys.argv[1:] if argv is None else argv
    if "--if-needed" in argv:
        with contextlib.suppress(OSError):
            if FAILED.read_text() == stamp():
                return 0
        if load_ahead() is not None:
            return 0
    print("compiling the coupled model's kernel ahead (once; about 40 s, minutes under load)...", file=sys.stderr)
    try:
        path = build()
    except Exception as error:  # no C compiler, a numba without pycc: the JIT stays the way
        BUILD_DIR.mkdir(parents=True, exist_ok=True)
        FAILED.write_text(stamp())
        print(f"no kernel built ahead ({type(error).__name__}: {' '.join(str(error).split())[:200]}); numba's JIT "
              "compiles it at first use instead", file=sys.stderr)
        return 1
    FAILED.unlink(missing_ok=True)
    print(f"built {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
