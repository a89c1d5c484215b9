"""The one place that decides how numerical kernels are compiled.

Kernels are numba ``njit`` functions over float64 scalars and arrays: a 512 Hz closed
loop spends most of its time in tiny per-tick computations where Python/numpy call
overhead, not arithmetic, would dominate. ``cache=True`` keeps start-up of nodes and test
processes short; ``fastmath`` stays off so results are reproducible to the bit.
Set ``NUMBA_DISABLE_JIT=1`` to run every kernel as plain Python (debugging, coverage).

numba invalidates a cached function only when its own file changes, not when a kernel it
inlines from another file does: an edited model would keep running in the batch loop's
stale machine code. So the cache lives in a folder named after a hash of every file that
defines kernels or the constants they read (:func:`kernel_fingerprint`); any edit there
compiles afresh once. The folder is under ``$NUMBA_CACHE_DIR`` if set, else under the
user's cache directory.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

__all__ = ["KERNEL_SOURCES", "cache_dir", "kernel_fingerprint", "njit"]

PACKAGE = Path(__file__).resolve().parent
#: Files whose code or constants end up inside compiled kernels (globs relative to the package).
KERNEL_SOURCES = ("_jit.py", "frames.py", "models/*.py", "sensors/*.py", "autopilot/*.py", "engine/batch.py",
                  "engine/faults.py", "engine/lockstep.py", "engine/robobee_loop.py", "engine/fourbar_loop.py")


def kernel_fingerprint(root: Path = PACKAGE) -> str:
    """Hash of the kernel sources under ``root`` (file names and contents)."""
    digest = hashlib.sha256()
    for path in sorted({p for pattern in KERNEL_SOURCES for p in root.glob(pattern)}):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir(root: Path = PACKAGE) -> Path:
    """Where the kernels of the sources under ``root`` are cached."""
    base = os.environ.get("NUMBA_CACHE_DIR") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "flapping_sil" / "numba"
    return Path(base) / f"kernels-{kernel_fingerprint(root)}"


# Read by numba when each cached function is decorated, so it must be set before any is.
numba.config.CACHE_DIR = str(cache_dir())

njit = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")
