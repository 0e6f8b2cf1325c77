"""numba for the lab's compiled loops (sensors_kernel.py), with its cache kept out of the installed
package: the same decorator as control/predict/jit.py (sim/ may not import control/, so it has its
own), the same cache folder (~/.cache/amc/numba, or $XDG_CACHE_HOME/amc/numba, unless the user set
`NUMBA_CACHE_DIR`). No fastmath: no reassociation and no fused multiply-add contraction, so a
loop's bits are its source's order.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                                            / "amc" / "numba"))

import numba  # noqa: E402  (after NUMBA_CACHE_DIR)

__all__ = ["compiled"]

compiled = numba.njit(cache=True)
"""`numba.njit(cache=True)`: compiled once per install and CPU, then loaded from the cache."""
