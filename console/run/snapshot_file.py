"""History snapshots (console/run/history.py) as files: a recording carries them, so that a replay
can restore a moment and fly on from it.

A snapshot file is one `.npz` (numpy's zip of `.npy` arrays, read with `allow_pickle=False`)
holding the snapshot's numeric arrays as `a0`, `a1`, ... and, as the uint8 array `graph`, a JSON
document (format `amc-snapshot`, `VERSION`) that describes the object graph around them. Nothing in
a file is unpickled or evaluated: a recording may come from someone else. Decoding builds only

- JSON values, lists, tuples, dicts (any JSON-able keys), sets, `collections.deque`, complex
  numbers, numpy scalars, arrays (and views of arrays stored in the same file), numpy's random
  generators (by their bit generator's state) and seed sequences;
- instances of classes defined in an already imported `amc.` module, made with `object.__new__`
  and given their attributes (no `__init__`, `__setstate__` or `__reduce__` is called), enums of
  those modules by value, their functions and the bound methods of decoded objects;
- references to modules already imported from `ALLOWED_MODULES`.

What a snapshot shares with the live run rather than copies (see history.py) is not stored: the
MjModel, the run's own runner, lab, MjData and telemetry, objects whose class sets
`snapshot_shared = True` (trained models, QP backends) and read-only constant arrays. The file
names each by where it sits in the object graph, and decoding takes it from a template runner
built from the same mission (`template`): a constant array must match the one stored by its
SHA-256, a shared object by its class, or decoding fails with `SnapshotFileError` (read-only arrays
up to `CONST_STORED_BYTES` are stored as well and used when the template's differs: caches keep
read-only results of the flight).

The lab's MjData is stored as its arrays whose sizes the model fixes (state, positions, velocities,
forces, sensors, warm start: everything one physics step reads or the lab reads between steps);
the contacts, which live in MuJoCo's arena, are found again from the stored positions
(`mj_collision`), as the step that made them did.
"""

from __future__ import annotations

import collections
import enum
import hashlib
import json
import math
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from types import BuiltinFunctionType, FunctionType, MethodType, ModuleType
from typing import TYPE_CHECKING, Any, Iterable

import mujoco
import numpy as np

from amc.console.run.history import Snapshot, owns_constant_memory

if TYPE_CHECKING:
    from amc.console.run.runner import Runner

__all__ = ["SnapshotFileError", "SnapshotInfo", "VERSION", "ALLOWED_MODULES", "write_snapshot", "read_snapshot",
           "snapshot_info", "list_snapshots", "snapshot_name", "code_fingerprint"]

VERSION = 1
"""The format's version; a reader refuses others."""
FORMAT = "amc-snapshot"
ALLOWED_MODULES = ("amc", "numpy", "mujoco", "piqp", "daqp", "qpsolvers", "scipy", "math")
"""Top-level packages a snapshot may name a module of (only if already imported)."""
_CLASS_MODULES = ("amc.",)
CONST_STORED_BYTES = 16384
"""Read-only arrays up to this size [bytes] are stored too (caches keep read-only results); larger
ones (the reservoir's matrices, trained readouts) must be the template's."""
"""Where a snapshot's classes and functions may come from."""


class SnapshotFileError(ValueError):
    """A snapshot that cannot be written or read: names the file (or the object) and why."""


@dataclass(frozen=True)
class SnapshotInfo:
    """A snapshot file's header."""

    path: Path
    k: int
    """Ticks flown [-]."""
    t: float
    """Flight time [s]."""
    mission_toml: str
    """The mission as flown at that moment (the template runner is built from it)."""
    controller: str
    predictor: str


def snapshot_name(k: int) -> str:
    """The file name of the snapshot after k ticks."""
    return f"snapshot-{k:09d}.npz"


# ------------------------------------------------------------------------------ encoding
class _Encoder:
    def __init__(self, live: dict[int, str]) -> None:
        self.live = live
        self.arrays: list[np.ndarray] = []
        self.owner_index: dict[int, int] = {}
        self.memo: dict[int, int] = {}          # id -> index of the node that defined it
        self.keep: list[Any] = []               # keep encoded objects alive (ids stay unique)
        self.count = 0

    def _define(self, o: Any, node: dict[str, Any]) -> dict[str, Any]:
        self.memo[id(o)] = self.count
        self.keep.append(o)
        node["#"] = self.count
        self.count += 1
        return node

    def _array(self, a: np.ndarray) -> int:
        if id(a) not in self.owner_index:
            self.owner_index[id(a)] = len(self.arrays)
            self.arrays.append(a)
            self.keep.append(a)
        return self.owner_index[id(a)]

    def encode(self, o: Any, path: tuple) -> Any:
        if o is None or isinstance(o, (bool, str)):
            return o
        if isinstance(o, int) and type(o) is int:
            return o
        if type(o) is float:
            return o if math.isfinite(o) else {"$": "float", "v": repr(o)}
        if id(o) in self.memo:
            return {"$": "ref", "i": self.memo[id(o)]}
        if id(o) in self.live:
            return {"$": "live", "what": self.live[id(o)]}
        if isinstance(o, np.generic):
            return {"$": "np", "dtype": o.dtype.str, "v": self.encode(o.item(), path)}
        if isinstance(o, np.ndarray):
            return self._ndarray(o, path)
        if isinstance(o, mujoco.MjModel):
            return {"$": "live", "what": "model"}
        if isinstance(o, mujoco.MjData):
            raise SnapshotFileError(f"snapshot: an MjData at {_path_text(path)} that is neither the lab's nor the run's")
        if isinstance(o, ModuleType):
            return {"$": "module", "name": o.__name__}
        if isinstance(o, complex):
            return {"$": "complex", "v": [o.real, o.imag]}
        if isinstance(o, (FunctionType, BuiltinFunctionType, type)) and not isinstance(o, MethodType):
            return {"$": "global", "mod": o.__module__, "qual": o.__qualname__}
        if isinstance(o, MethodType):
            return {"$": "method", "self": self.encode(o.__self__, path + (("a", "__self__"),)), "name": o.__name__}
        if isinstance(o, enum.Enum):
            return {"$": "enum", "cls": self._class(type(o)), "v": self.encode(o.value, path)}
        if isinstance(o, range):
            return {"$": "range", "v": [o.start, o.stop, o.step]}
        if isinstance(o, slice):
            return {"$": "slice", "v": [self.encode(x, path) for x in (o.start, o.stop, o.step)]}
        if isinstance(o, bytes):
            return {"$": "bytes", "hex": o.hex()}
        if getattr(type(o), "snapshot_shared", False):
            return self._define(o, {"$": "shared", "cls": self._class(type(o)), "path": _json_path(path)})
        if isinstance(o, np.random.Generator):
            bg = o.bit_generator
            return self._define(o, {"$": "rng", "bg": type(bg).__name__, "state": _jsonable(bg.state)})
        if isinstance(o, np.random.SeedSequence):
            return self._define(o, {"$": "seedseq", "entropy": o.entropy, "spawn_key": list(o.spawn_key),
                                    "pool_size": o.pool_size, "spawned": o.n_children_spawned})
        if type(o) is tuple:
            node = {"$": "tuple", "v": [self.encode(x, path + (("i", i),)) for i, x in enumerate(o)]}
            return self._define(o, node)
        if type(o) in (list, collections.deque, set, frozenset):
            node = self._define(o, {"$": type(o).__name__, "v": []})
            if isinstance(o, collections.deque):
                node["maxlen"] = o.maxlen
            items: Iterable[Any] = sorted(o, key=repr) if isinstance(o, (set, frozenset)) else o
            node["v"] = [self.encode(x, path + (("i", i),)) for i, x in enumerate(items)]
            return node
        if type(o) is dict:
            node = self._define(o, {"$": "dict", "v": []})
            node["v"] = [[self.encode(k, path), self.encode(v, path + (("k", _json_key(k)),))] for k, v in o.items()]
            return node
        return self._object(o, path)

    def _class(self, cls: type) -> list[str]:
        if not cls.__module__.startswith(_CLASS_MODULES):
            raise SnapshotFileError(f"snapshot: cannot store an object of {cls.__module__}.{cls.__qualname__}: "
                                    f"only classes of the amc package are stored")
        return [cls.__module__, cls.__qualname__]

    def _object(self, o: Any, path: tuple) -> dict[str, Any]:
        cls = type(o)
        node = self._define(o, {"$": "obj", "cls": self._class(cls)})
        lab = _is_lab(o)
        d = getattr(o, "__dict__", None)
        attrs: dict[str, Any] = {}
        if d is not None:
            for name, v in d.items():
                if lab and _mujoco_view(v):     # views into the MjData: the lab binds them anew
                    continue
                if lab and name == "data":
                    attrs[name] = _mjdata(v, self)
                    continue
                attrs[name] = self.encode(v, path + (("a", name),))
        for name in _slots(cls):
            if hasattr(o, name):
                attrs[name] = self.encode(getattr(o, name), path + (("a", name),))
        node["a"] = attrs
        return node

    def _ndarray(self, a: np.ndarray, path: tuple) -> dict[str, Any]:
        if a.dtype == object:
            node = self._define(a, {"$": "objarray", "shape": list(a.shape), "v": []})
            node["v"] = [self.encode(x, path + (("i", i),)) for i, x in enumerate(a.ravel().tolist())]
            return node
        if owns_constant_memory(a):        # the run's constant, or a read-only result kept (a cache's): small ones are stored
            node = {"$": "const", "path": _json_path(path), "sha256": _sha(a), "shape": list(a.shape),
                    "dtype": a.dtype.str}
            if a.nbytes <= CONST_STORED_BYTES:
                node["i"] = self._array(np.array(a, copy=True))
            return self._define(a, node)
        own = a
        while isinstance(own.base, np.ndarray):
            own = own.base
        if own is a:
            return self._define(a, {"$": "array", "i": self._array(a)})
        offset = a.__array_interface__["data"][0] - own.__array_interface__["data"][0]
        return self._define(a, {"$": "view", "of": self._array(own), "offset": int(offset), "shape": list(a.shape),
                                "strides": list(a.strides), "dtype": a.dtype.str})


def _slots(cls: type) -> list[str]:
    out: list[str] = []
    for c in cls.__mro__:
        s = c.__dict__.get("__slots__", ())
        out += [s] if isinstance(s, str) else [n for n in s if n not in ("__dict__", "__weakref__")]
    return out


def _mujoco_view(v: Any) -> bool:
    """An array in MuJoCo's memory, or a list of MjData's warning records."""
    if isinstance(v, np.ndarray):
        while isinstance(v.base, np.ndarray):
            v = v.base
        return v.base is not None
    return isinstance(v, list) and bool(v) and all(isinstance(w, mujoco.MjWarningStat) for w in v)


def _is_lab(o: Any) -> bool:
    return type(o).__module__ == "amc.sim.lab" and type(o).__name__ == "Lab"


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _json_key(k: Any) -> Any:
    return k if isinstance(k, (str, int, float, bool)) or k is None else repr(k)


def _json_path(path: tuple) -> list:
    return [list(step) for step in path]


def _path_text(path: Iterable) -> str:
    out = ""
    for kind, key in path:
        out += f".{key}" if kind == "a" else f"[{key!r}]"
    return out or "(root)"


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return {"$nd": o.dtype.str, "v": o.tolist()}
    if isinstance(o, np.generic):
        return o.item()
    return o


def _unjsonable(o: Any) -> Any:
    if isinstance(o, dict):
        if "$nd" in o:
            return np.asarray(o["v"], dtype=np.dtype(o["$nd"]))
        return {k: _unjsonable(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_unjsonable(v) for v in o]
    return o


def _mjdata_fields(d: mujoco.MjData, model: mujoco.MjModel) -> list[str]:
    """The MjData arrays whose sizes the model fixes (not in MuJoCo's arena)."""
    fresh = _fresh_data(model)
    names = []
    for n in dir(d):
        if n.startswith("_"):
            continue
        a = getattr(d, n, None)
        if isinstance(a, np.ndarray) and a.size and a.dtype != object:
            b = getattr(fresh, n, None)
            if isinstance(b, np.ndarray) and b.shape == a.shape and not n.startswith(("efc_", "contact")):
                names.append(n)
    return names


_FRESH: dict[int, tuple[mujoco.MjModel, mujoco.MjData]] = {}


def _fresh_data(model: mujoco.MjModel) -> mujoco.MjData:
    got = _FRESH.get(id(model))
    if got is None or got[0] is not model:
        got = _FRESH[id(model)] = (model, mujoco.MjData(model))
    return got[1]


def _mjdata(d: mujoco.MjData, enc: _Encoder) -> dict[str, Any]:
    model = d.model if hasattr(d, "model") else None
    if model is None:
        raise SnapshotFileError("snapshot: the lab's MjData does not name its model")
    fields = {n: enc._array(np.array(getattr(d, n), copy=True)) for n in _mjdata_fields(d, model)}
    warnings = [[int(w.number), int(w.lastinfo)] for w in d.warning]
    return {"$": "mjdata", "fields": fields, "time": float(d.time), "warnings": warnings}


# ------------------------------------------------------------------------------ files
_CODE: list[str] = []
"""`code_fingerprint`'s answer, once computed."""


def code_fingerprint() -> str:
    """SHA-256 (first 16 hex digits) of the installed amc code: every .py file of amc.console,
    amc.control, amc.sim and amc.assets, by relative path and content. A snapshot is the object
    graph of the code that wrote it (attribute names, state layouts): another version's would
    decode into objects this code does not know how to fly, so `read_snapshot` refuses it."""
    if not _CODE:
        import amc.assets
        import amc.console
        import amc.control
        import amc.sim

        h = hashlib.sha256()
        for pkg in (amc.assets, amc.console, amc.control, amc.sim):
            root = Path(next(iter(pkg.__path__)))
            for f in sorted(root.rglob("*.py")):
                h.update(f"{pkg.__name__}/{f.relative_to(root).as_posix()}\0".encode())
                h.update(f.read_bytes())
        _CODE.append(h.hexdigest()[:16])
    return _CODE[0]


def write_snapshot(snap: Snapshot, runner: "Runner", path: Path | str, compress: bool = True) -> Path:
    """Write `snap` (taken of `runner`, whose live objects it names rather than copies) to `path`
    (an .npz, written whole or not at all). Raises SnapshotFileError for state it cannot store."""
    live = {id(runner): "runner", id(runner.lab): "lab", id(runner.lab.data): "data",
            id(runner.telemetry): "telemetry", id(runner.on_tick): "on_tick", id(runner.lab.model): "model"}
    enc = _Encoder(live)
    root = {"state": enc.encode(snap.state, (("r", "state"),)),
            "lab": enc.encode(snap.lab, (("r", "lab"),)),
            "model": enc.encode(snap.model, (("r", "model"),))}
    from amc.console.mission.schema import mission_to_toml

    header = {"format": FORMAT, "version": VERSION, "code": code_fingerprint(), "k": int(snap.k), "t": float(snap.t),
              "mission": mission_to_toml(snap.state["_mission"]), "controller": snap.state["controller_name"],
              "predictor": snap.state["predictor_name"], "root": root}
    graph = np.frombuffer(json.dumps(header, allow_nan=False).encode(), dtype=np.uint8)
    arrays = {f"a{i}": a for i, a in enumerate(enc.arrays)}
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as f:
        (np.savez_compressed if compress else np.savez)(f, graph=graph, **arrays)
    tmp.replace(path)
    return path


def _open(path: Path) -> tuple[dict[str, Any], Any]:
    try:
        z = np.load(path, allow_pickle=False)
        header = json.loads(bytes(z["graph"]).decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise SnapshotFileError(f"snapshot {str(path)!r}: not a readable snapshot file ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise SnapshotFileError(f"snapshot {str(path)!r}: not an {FORMAT} file")
    if header.get("version") != VERSION:
        raise SnapshotFileError(f"snapshot {str(path)!r}: format version {header.get('version')!r}, this console "
                                f"reads version {VERSION}")
    return header, z


def snapshot_info(path: Path | str) -> SnapshotInfo:
    """A snapshot file's header (raises SnapshotFileError)."""
    path = Path(path)
    header, z = _open(path)
    z.close()
    try:
        return SnapshotInfo(path, int(header["k"]), float(header["t"]), str(header["mission"]),
                            str(header["controller"]), str(header["predictor"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise SnapshotFileError(f"snapshot {str(path)!r}: incomplete header ({exc})") from exc


def list_snapshots(folder: Path | str) -> list[SnapshotInfo]:
    """The snapshots of a recording folder (its `snapshots/`), oldest first; unreadable files are
    left out."""
    d = Path(folder) / "snapshots"
    out = []
    for p in sorted(d.glob("snapshot-*.npz")) if d.is_dir() else []:
        try:
            out.append(snapshot_info(p))
        except SnapshotFileError:
            continue
    return sorted(out, key=lambda s: s.k)


class _Decoder:
    def __init__(self, path: Path, z: Any, template: "Runner") -> None:
        self.path = path
        self.z = z
        self.template = template
        self.nodes: dict[int, Any] = {}
        self.arrays: dict[int, np.ndarray] = {}
        self.troot = {"state": {k: v for k, v in template.__dict__.items() if k not in ("telemetry", "on_tick", "lab")},
                      "lab": template.lab, "model": None}
        self.live = {"runner": template, "lab": template.lab, "data": template.lab.data, "model": template.lab.model,
                     "telemetry": template.telemetry, "on_tick": template.on_tick}

    def fail(self, why: str) -> SnapshotFileError:
        return SnapshotFileError(f"snapshot {str(self.path)!r}: {why}")

    def array(self, i: Any) -> np.ndarray:
        if not isinstance(i, int) or i < 0:
            raise self.fail(f"bad array index {i!r}")
        if i not in self.arrays:
            try:
                self.arrays[i] = np.array(self.z[f"a{i}"], copy=True)
            except KeyError as exc:
                raise self.fail(f"array a{i} is missing") from exc
        return self.arrays[i]

    def follow(self, path: list) -> Any:
        if not path or path[0][0] != "r" or path[0][1] not in self.troot:
            raise self.fail(f"bad path {path!r}")
        o: Any = self.troot[path[0][1]]
        if path[0][1] == "state":
            o = dict(o)
            extras = getattr(self, "extras", None)
            if extras:
                o["__extras__"] = extras
        for kind, key in path[1:]:
            try:
                if kind == "a":
                    o = getattr(o, key)
                elif kind == "k":
                    o = o[key]
                elif kind == "i":
                    o = list(o)[key] if isinstance(o, (set, frozenset)) else o[key]
                else:
                    raise KeyError(kind)
            except (AttributeError, KeyError, IndexError, TypeError):
                return _MISSING
        return o

    def cls(self, spec: Any) -> type:
        if not (isinstance(spec, list) and len(spec) == 2 and all(isinstance(s, str) for s in spec)):
            raise self.fail(f"bad class {spec!r}")
        mod, qual = spec
        if not mod.startswith(_CLASS_MODULES) or mod not in sys.modules:
            raise self.fail(f"class {mod}.{qual} is not of an imported amc module")
        o: Any = sys.modules[mod]
        for part in qual.split("."):
            if part.startswith("<"):
                raise self.fail(f"class {mod}.{qual} cannot be named")
            o = getattr(o, part, None)
        if not isinstance(o, type) or not o.__module__.startswith(_CLASS_MODULES):
            raise self.fail(f"{mod}.{qual} is not an amc class")
        return o

    def decode(self, n: Any) -> Any:
        if n is None or isinstance(n, (bool, int, float, str)):
            return n
        if not isinstance(n, dict) or "$" not in n:
            raise self.fail(f"bad node {str(n)[:80]!r}")
        kind = n["$"]
        fn = getattr(self, f"_{kind}", None)
        if fn is None:
            raise self.fail(f"unknown node kind {kind!r}")
        return fn(n)

    def _def(self, n: dict, o: Any) -> Any:
        if "#" in n:
            self.nodes[n["#"]] = o
        return o

    def _ref(self, n: dict) -> Any:
        if n.get("i") not in self.nodes:
            raise self.fail(f"reference to object {n.get('i')!r} before it was made")
        return self.nodes[n["i"]]

    def _live(self, n: dict) -> Any:
        if n.get("what") not in self.live:
            raise self.fail(f"unknown live object {n.get('what')!r}")
        return self.live[n["what"]]

    def _float(self, n: dict) -> float:
        if n.get("v") not in ("nan", "inf", "-inf"):
            raise self.fail(f"bad float {n.get('v')!r}")
        return float(n["v"])

    def _dtype(self, spec: Any) -> np.dtype:
        """A plain numeric, boolean or text dtype (never one holding Python objects)."""
        try:
            dt = np.dtype(str(spec))
        except TypeError as exc:
            raise self.fail(f"bad dtype {spec!r}") from exc
        if dt.hasobject or dt.kind not in "biufcSU":
            raise self.fail(f"dtype {spec!r} is not a plain number or text type")
        return dt

    def _np(self, n: dict) -> Any:
        return self._dtype(n["dtype"]).type(self.decode(n["v"]))

    def _complex(self, n: dict) -> complex:
        re_, im = n["v"]
        return complex(float(re_), float(im))

    def _range(self, n: dict) -> range:
        return range(*[int(x) for x in n["v"]])

    def _slice(self, n: dict) -> slice:
        return slice(*[self.decode(x) for x in n["v"]])

    def _bytes(self, n: dict) -> bytes:
        return bytes.fromhex(n["hex"])

    def _module(self, n: dict) -> ModuleType:
        name = n.get("name")
        if not isinstance(name, str) or name.split(".")[0] not in ALLOWED_MODULES or name not in sys.modules:
            raise self.fail(f"module {name!r} is not one a snapshot may name")
        return sys.modules[name]

    def _global(self, n: dict) -> Any:
        mod, qual = n.get("mod"), n.get("qual")
        if mod == "builtins" and qual in _BUILTIN_TYPES:
            return _BUILTIN_TYPES[qual]
        numpy_type = isinstance(mod, str) and mod.split(".")[0] == "numpy"
        if not isinstance(mod, str) or not (mod.startswith(_CLASS_MODULES) or numpy_type) or mod not in sys.modules:
            raise self.fail(f"function {mod}.{qual} is not of an imported amc module")
        o: Any = sys.modules[mod]
        for part in str(qual).split("."):
            if part.startswith("<"):
                raise self.fail(f"{mod}.{qual} cannot be named")
            o = getattr(o, part, None)
        if not callable(o) or (numpy_type and not isinstance(o, type)):
            raise self.fail(f"{mod}.{qual} is not a function or class")
        return o

    def _method(self, n: dict) -> Any:
        owner = self.decode(n["self"])
        name = n.get("name")
        f = getattr(type(owner), str(name), None)
        if not isinstance(f, FunctionType) or not getattr(f, "__module__", "").startswith(_CLASS_MODULES):
            raise self.fail(f"{type(owner).__qualname__}.{name} is not a method of an amc class")
        return getattr(owner, name)

    def _enum(self, n: dict) -> Any:
        c = self.cls(n["cls"])
        if not issubclass(c, enum.Enum):
            raise self.fail(f"{c.__qualname__} is not an enum")
        return c(self.decode(n["v"]))

    def _shared(self, n: dict) -> Any:
        c = self.cls(n["cls"])
        o = self.follow(n["path"])
        if type(o) is not c:
            raise self.fail(f"{c.__qualname__} at {_path_text(n['path'][1:])}: this run has "
                            f"{type(o).__qualname__ if o is not _MISSING else 'nothing'} there (a different "
                            "controller or predictor than the snapshot's)")
        return self._def(n, o)

    def _const(self, n: dict) -> Any:
        o = self.follow(n["path"])
        if not isinstance(o, np.ndarray) or list(o.shape) != n["shape"] or o.dtype.str != n["dtype"] \
                or _sha(o) != n["sha256"]:
            if "i" in n:
                a = self.array(n["i"])
                if list(a.shape) != n["shape"] or a.dtype.str != n["dtype"]:
                    raise self.fail("a stored read-only array of the wrong shape")
                a.flags.writeable = False
                return self._def(n, a)
            raise self.fail(f"the constant array at {_path_text(n['path'][1:])} differs from this run's (another "
                            "model file or mission?)")
        return self._def(n, o)

    def _rng(self, n: dict) -> np.random.Generator:
        name = n.get("bg")
        if name not in ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64"):
            raise self.fail(f"bit generator {name!r} is not one numpy ships")
        bg = getattr(np.random, name)()
        try:
            bg.state = _unjsonable(n["state"])
        except (TypeError, ValueError, KeyError) as exc:
            raise self.fail(f"bad {name} state ({exc})") from exc
        return self._def(n, np.random.Generator(bg))

    def _seedseq(self, n: dict) -> np.random.SeedSequence:
        return self._def(n, np.random.SeedSequence(n["entropy"], spawn_key=tuple(n["spawn_key"]),
                                                   pool_size=int(n["pool_size"]),
                                                   n_children_spawned=int(n["spawned"])))

    def _tuple(self, n: dict) -> tuple:
        return self._def(n, tuple(self.decode(x) for x in n["v"]))

    def _list(self, n: dict) -> list:
        out: list = self._def(n, [])
        out.extend(self.decode(x) for x in n["v"])
        return out

    def _deque(self, n: dict) -> collections.deque:
        out: collections.deque = self._def(n, collections.deque(maxlen=n.get("maxlen")))
        out.extend(self.decode(x) for x in n["v"])
        return out

    def _set(self, n: dict) -> set:
        out: set = self._def(n, set())
        out.update(self.decode(x) for x in n["v"])
        return out

    def _frozenset(self, n: dict) -> frozenset:
        return self._def(n, frozenset(self.decode(x) for x in n["v"]))

    def _dict(self, n: dict) -> dict:
        out: dict = self._def(n, {})
        for k, v in n["v"]:
            out[self.decode(k)] = self.decode(v)
        return out

    def _objarray(self, n: dict) -> np.ndarray:
        a = self._def(n, np.empty(tuple(int(s) for s in n["shape"]), dtype=object))
        flat = [self.decode(x) for x in n["v"]]
        if len(flat) != a.size:
            raise self.fail("object array of the wrong size")
        a.ravel()[:] = flat
        return a

    def _array(self, n: dict) -> np.ndarray:
        return self._def(n, self.array(n["i"]))

    def _view(self, n: dict) -> np.ndarray:
        own = self.array(n["of"])
        try:
            v = np.ndarray(tuple(int(s) for s in n["shape"]), self._dtype(n["dtype"]), buffer=own,
                           offset=int(n["offset"]), strides=tuple(int(s) for s in n["strides"]))
        except (TypeError, ValueError) as exc:
            raise self.fail(f"bad array view ({exc})") from exc
        return self._def(n, v)

    def _obj(self, n: dict) -> Any:
        c = self.cls(n["cls"])
        if issubclass(c, enum.Enum) or getattr(c, "snapshot_shared", False):
            raise self.fail(f"{c.__qualname__} cannot be made from a snapshot")
        o = self._def(n, object.__new__(c))
        attrs = n.get("a", {})
        if not isinstance(attrs, dict):
            raise self.fail(f"bad attributes of {c.__qualname__}")
        slots = set(_slots(c))
        lab = _is_lab(o)
        values: dict[str, Any] = {}
        for name, v in attrs.items():
            values[name] = self._labdata(v) if lab and name == "data" else self.decode(v)
        for name, v in values.items():
            if name in slots:
                object.__setattr__(o, name, v)
            elif hasattr(o, "__dict__"):
                o.__dict__[name] = v
            else:
                raise self.fail(f"{c.__qualname__} has no attribute {name!r}")
        return o

    def _labdata(self, n: dict) -> mujoco.MjData:
        if not isinstance(n, dict) or n.get("$") != "mjdata":
            raise self.fail("the lab's MjData is missing")
        model = self.template.lab.model
        d = mujoco.MjData(model)
        for name, i in n["fields"].items():
            target = getattr(d, name, None) if isinstance(name, str) and not name.startswith("_") else None
            saved = self.array(i)
            if not isinstance(target, np.ndarray) or target.shape != saved.shape:
                raise self.fail(f"MjData.{name} does not fit this model")
            target[...] = saved
        d.time = float(n["time"])
        for w, (number, info) in zip(d.warning, n["warnings"]):
            w.number, w.lastinfo = int(number), int(info)
        mujoco.mj_collision(model, d)      # the contacts the last step found, from the same positions
        return d


_MISSING = object()
_BUILTIN_TYPES = {t.__name__: t for t in (float, int, bool, str, tuple, list, dict, complex)}


def read_snapshot(path: Path | str, template: "Runner", extras: dict[str, Any] | None = None) -> Snapshot:
    """The snapshot in `path`, its shared objects and constants taken from `template` (a runner
    built from the snapshot's mission: `snapshot_info(path).mission_toml`) and `extras` (the
    template's extras, as History has them). Restore it with `history.restore(template, snap,
    extras, rewind=False)` after `template.telemetry.start_at(snap.k)`. Raises SnapshotFileError."""
    path = Path(path)
    header, z = _open(path)
    if header.get("code") != code_fingerprint():
        z.close()
        raise SnapshotFileError(f"snapshot {str(path)!r}: written by another version of amc (code "
                                f"{header.get('code', 'unrecorded')}, this console's {code_fingerprint()}); its "
                                "recording replays, but only the version that wrote it can fly on from it")
    try:
        dec = _Decoder(path, z, template)
        dec.extras = dict(extras or {})
        root = header["root"]
        state = dec.decode(root["state"])
        lab = dec.decode(root["lab"])
        model = dec.decode(root["model"])
        k, t = int(header["k"]), float(header["t"])
    except SnapshotFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, RecursionError) as exc:
        raise SnapshotFileError(f"snapshot {str(path)!r}: malformed ({type(exc).__name__}: {exc})") from exc
    finally:
        z.close()
    if not isinstance(state, dict) or not _is_lab(lab) or not isinstance(model, dict):
        raise SnapshotFileError(f"snapshot {str(path)!r}: malformed (state, lab or model of the wrong kind)")
    return Snapshot(k=k, t=t, state=state, lab=lab, model=model)

