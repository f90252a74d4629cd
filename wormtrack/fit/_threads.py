"""Keep OpenBLAS to one thread while the fit alternates BLAS calls with numba's parallel batches.

The simulator discretises each new (k, c) with ``scipy.linalg.expm``, whose small
matrix products wake OpenBLAS's thread pool right after numba's pool has run; on
a machine with two cores the two pools then fight, and a 7x7 ``expm`` that takes
10 µs alone took 5-9 ms (measured). One BLAS thread costs nothing at these sizes.
This is what ``threadpoolctl`` does, for the OpenBLAS builds numpy and scipy ship.
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
from collections.abc import Iterator

_SYMBOLS = (
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
)


def _loaded_openblas() -> list[str]:
    if not sys.platform.startswith("linux"):
        return []
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            paths = {line.split()[-1] for line in maps if "openblas" in line.lower() and "/" in line}
    except OSError:
        return []
    return sorted(p for p in paths if p.endswith(".so") or ".so." in p)


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit every loaded OpenBLAS to one thread inside the block (no-op where unknown)."""
    restore = []
    for path in _loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in _SYMBOLS:
            getter, setter = getattr(lib, get_name, None), getattr(lib, set_name, None)
            if getter is None or setter is None:
                continue
            getter.restype = ctypes.c_int
            setter.argtypes = [ctypes.c_int]
            before = int(getter())
            if before != 1:
                setter(1)
                restore.append((setter, before))
            break
    try:
        yield
    finally:
        for setter, before in restore:
            setter(before)
