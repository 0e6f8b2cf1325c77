"""numba for the lab's compiled loops (sensors_kernel.py), with its cache kept out of the installed
package: the same decorator as control/predict/jit.py (sim/ may not import control/, so it has its
own), the same cache folder (~/.cache/amc/numba, or $XDG_CACHE_HOME/amc/numba, unless the user set
`NUMBA_CACHE_DIR`). No fastmath: no reassociation and no fused multiply-add contraction, so a
loop's bits are its source's order.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                                            / "amc" / "numba"))

import numba  # noqa: E402  (after NUMBA_CACHE_DIR)

__all__ = ["compiled", "compiled_with"]

compiled = numba.njit(cache=True)
"""`numba.njit(cache=True)`: compiled once per install and CPU, then loaded from the cache."""


def _stamp(module: ModuleType) -> tuple[float, int]:
    st = os.stat(module.__file__)
    return st.st_mtime, st.st_size


def compiled_with(*modules: ModuleType) -> Callable[[Callable[..., Any]], Any]:
    """`compiled` for a loop that calls the compiled loops of other modules (sim/lab_kernel.py).

    numba's cache entry is stale only when the caller's own source file changed: a loop inlined
    from another module would be loaded as it was when cached (numba's documented limitation). Here
    the entry's stamp is the caller's and those modules' (modification time and size of each), so
    an edit to any of them recompiles the caller. Where numba's cache has another layout, the
    decorator raises, not cache silently (tests/sim/test_kernels.py checks the stamp)."""

    def wrap(fn: Callable[..., Any]) -> Any:
        d = compiled(fn)
        cache_file = getattr(d, "_cache")._cache_file     # numba's FunctionCache's IndexDataCacheFile
        if not hasattr(cache_file, "_source_stamp"):
            raise RuntimeError("numba's cache has no _source_stamp: compiled_with needs updating")
        cache_file._source_stamp = (cache_file._source_stamp, *(_stamp(m) for m in modules))
        return d

    return wrap
