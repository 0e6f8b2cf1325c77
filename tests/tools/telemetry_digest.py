"""Digests of run folders' telemetry, to show that a refactoring left every flight's bits alone.

    amc run MISSION --out A/MISSION ...         (at the commit before, for each mission)
    amc run MISSION --out B/MISSION ...         (at the commit after)
    python tests/tools/telemetry_digest.py A > a.txt; python tests/tools/telemetry_digest.py B > b.txt
    diff a.txt b.txt                            (empty: bit-identical)

Each line: folder, ticks, SHA-256 of every telemetry.npz array but the wall-time ones (`*_us`), and
for a session recording the same over its telemetry.mcap columns (metadata, which holds the
recording's wall-clock start, left out).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        if k.endswith("_us") or k == "metadata":
            continue
        v = np.asarray(arrays[k])
        h.update(k.encode())
        h.update(np.ascontiguousarray(v).tobytes() if v.dtype.kind in "fiub" else repr(v.tolist()).encode())
    return h.hexdigest()[:16]


def main(root: str) -> None:
    for d in sorted(p for p in Path(root).iterdir() if p.is_dir()):
        if (d / "telemetry.npz").is_file():
            with np.load(d / "telemetry.npz") as z:
                a = {k: z[k] for k in z.files}
            print(d.name, len(a["t"]), _digest(a))
        if (d / "telemetry.mcap").is_file():
            from amc.console.record.session_files import read_telemetry

            print(d.name, "mcap", _digest(read_telemetry(d / "telemetry.mcap")))


if __name__ == "__main__":
    main(sys.argv[1])
