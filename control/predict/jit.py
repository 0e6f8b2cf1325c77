"""numba for control's compiled loops (the predictors', the MPC's reference, the ellipse's window,
the arm's pseudo-inverse, the supervisor's and the measurement adapter's tick) and the console's
telemetry row (console/run/row_kernel.py), with its cache kept out of the installed package.

numba compiles a function on its first call and, with `cache=True`, keeps the machine code on disk
under `NUMBA_CACHE_DIR`, which it reads once, when it loads: this module sets it first, to the
user's cache folder (~/.cache/amc/numba, or $XDG_CACHE_HOME/amc/numba) unless the user set it, so
nothing is written into site-packages (where that folder cannot be made, numba falls back to a
`__pycache__` beside the source). `compiled` is the one decorator they use: no fastmath, so
no reassociation and no fused multiply-add contraction (the loops' bits are their source's order).
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                                            / "amc" / "numba"))

import numba  # noqa: E402  (after NUMBA_CACHE_DIR)
from llvmlite import ir  # noqa: E402
from numba.core import cgutils, types  # noqa: E402
from numba.core.extending import intrinsic  # noqa: E402

__all__ = ["compiled", "fma"]

compiled = numba.njit(cache=True)
"""`numba.njit(cache=True)`: compiled once per install and CPU, then loaded from the cache."""


@intrinsic
def fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    """a b + c rounded once (LLVM's `llvm.fma.f64`: the fused instruction where the CPU has one,
    else a correctly rounded software version, so the same bits on every CPU), for compiled
    code only. numpy's BLAS (OpenBLAS here) forms its small products as chains of fused
    multiply-adds, fma(a2, b2, fma(a1, b1, a0 b0)); a loop that is to give their bits must too,
    and numba has no `math.fma` (Python 3.11) and contracts nothing by itself (no fastmath)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen
