"""A run's recent history as exact snapshots: scrub back to any tick and fly on from there.

A `Snapshot` holds everything a `Runner` needs to continue bit for bit as it would have from that
tick: the lab (MuJoCo state, autopilot, servo bus, sensors and every noise generator: `Lab.clone`),
the controller (MPC state, plan, filters), the predictor (ESN state, RLS's W_out and Phi, its rings,
the combination weights), the supervisor, the reference (the peg-in-hole sequencer's phase), the
measurement adapter's filters and the metrics' streaming statistics. It is a deep copy of the
runner's state, except for what never changes during a run and is shared:

- the MjModel, modules, functions and classes;
- objects whose class sets `snapshot_shared = True`: trained models, and QP backends whose
  workspaces cannot be copied (PIQP's). Such an object's `forget()`, where it has one, is called
  when a snapshot is taken and when one is restored: a PIQP workspace's solutions depend in their
  last bits on the updates it went through, so from a snapshot on, both the original flight and
  every restored one set their workspaces up anew;
- read-only numpy arrays that own their memory (or whose bases are all read-only): constants such
  as the reservoir's W and the offline readout W0.

The MjModel is shared but for the arrays a run may change (the task objects' placements), which a
snapshot copies.

`History` takes a snapshot every `every_s` seconds of flight, keeps those of the last `keep_s`
seconds (and only while the telemetry still holds their rows: a branch keeps the plots' rows
before it), and `branch(k)` brings the runner back to tick k: it restores the newest snapshot at or
before k and flies the ticks in between again (identical, so nothing is approximated), without the
runner's `on_tick` listeners but those of the history's extras (the referee's watch: its state
follows the flight, so snapshots copy it with the runner). The continuation that was flown from k on is returned (the ghost the
console draws) and its snapshots are dropped: the next flight from k is a new branch.

The telemetry's rows from k on are dropped (`Telemetry.rewind`); the wall-time columns (tick_us,
predictor_us, controller_us) of re-flown ticks are new measurements, everything else is the bits
of the first flight.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from types import BuiltinFunctionType, FunctionType, ModuleType
from typing import TYPE_CHECKING, Any, Iterator

import mujoco
import numpy as np

if TYPE_CHECKING:
    from amc.console.run.runner import Runner
    from amc.sim.lab import Lab

__all__ = ["Branch", "History", "Snapshot", "capture", "restore", "forget_shared", "owns_constant_memory", "HISTORY_EVERY_S"]

HISTORY_EVERY_S = 4.096
"""Flight time between two snapshots of the console's timeline [s]: half a telemetry block at 500 Hz
(2048 ticks), so every second snapshot falls on a block boundary, where a recording stores it
(console/record/recorder.py: nothing of the telemetry's rows needs storing with it)."""

_NOT_STATE = ("telemetry", "on_tick", "lab")
"""Runner attributes a snapshot does not deep-copy: the telemetry (rewound instead), the listeners
(the console's, not the flight's) and the lab (cloned by its own method)."""

_MODEL_FIELDS = ("body_pos", "body_quat", "geom_pos", "geom_size", "geom_rbound", "geom_aabb", "qpos0")
"""The MjModel arrays a run may change (the peg-in-hole task's objects, moved by the operator:
sim/peg_scene.py); a snapshot keeps copies of them, the rest of the model never changes."""

_ATOMS = (type(None), bool, int, float, complex, str, bytes, type, FunctionType, BuiltinFunctionType, range, slice)


def owns_constant_memory(a: np.ndarray) -> bool:
    """True when a and every array it views are read-only: nothing can change its values."""
    while a is not None:
        if a.flags.writeable:
            return False
        a = a.base if isinstance(a.base, np.ndarray) else None
    return True


def _owner(a: np.ndarray) -> np.ndarray:
    """The array that owns a's memory (a itself when it owns it)."""
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


def _is_shared(o: Any) -> bool:
    """Objects a snapshot shares rather than copies (see the module docstring; arrays aside)."""
    return isinstance(o, (ModuleType, mujoco.MjModel)) or getattr(type(o), "snapshot_shared", False)


def _reachable(roots: list[Any]) -> Iterator[Any]:
    """Every object reachable from `roots` through containers, attributes, slots and bound methods,
    each once, atoms left out; the inside of arrays (but object arrays), MuJoCo's data and shared
    objects is not entered."""
    seen: set[int] = set()
    stack = list(roots)
    while stack:
        o = stack.pop()
        if id(o) in seen or isinstance(o, _ATOMS):
            continue
        seen.add(id(o))
        yield o
        if isinstance(o, np.ndarray):
            if o.dtype == object:
                stack.extend(o.ravel().tolist())
        elif isinstance(o, mujoco.MjData) or _is_shared(o):
            pass
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif isinstance(o, (list, tuple, set, frozenset)):
            stack.extend(o)
        else:
            d = getattr(o, "__dict__", None)
            if d is not None:
                stack.extend(d.values())
            for name in getattr(type(o), "__slots__", ()):
                if hasattr(o, name):
                    stack.append(getattr(o, name))
            func_self = getattr(o, "__self__", None)     # bound methods
            if func_self is not None:
                stack.append(func_self)


def _memo(roots: list[Any], runner: "Runner") -> dict[int, Any]:
    """deepcopy's memo for a copy of `roots`: every shared object maps to itself, and every other
    numpy array to a copy, views rebuilt as views of their owner's copy (deepcopy alone would cut
    them loose: the MPC writes its decision vector through a view, the ESN its regressor)."""
    memo: dict[int, Any] = {id(o): o for o in (runner, runner.lab, runner.lab.model, runner.lab.data, runner.telemetry,
                                               runner.on_tick)}
    owners: dict[int, np.ndarray] = {}
    for o in _reachable(roots):
        if _is_shared(o):
            memo[id(o)] = o
        elif isinstance(o, np.ndarray) and o.dtype != object:
            if owns_constant_memory(o):
                memo[id(o)] = o
                continue
            own = _owner(o)
            if id(own) not in owners:
                owners[id(own)] = own.copy(order="K")
                memo[id(own)] = owners[id(own)]
            if o is not own:
                offset = o.__array_interface__["data"][0] - own.__array_interface__["data"][0]
                memo[id(o)] = np.ndarray(o.shape, o.dtype, buffer=owners[id(own)], offset=offset, strides=o.strides)
    return memo


@dataclass
class Snapshot:
    """The runner's state after `k` ticks (`t` = k dt seconds of flight)."""

    k: int
    t: float
    state: dict[str, Any]
    """The runner's attributes but _NOT_STATE, deep-copied (shared constants aside)."""
    lab: "Lab"
    """A clone of the lab."""
    model: dict[str, np.ndarray]
    """Copies of the model's `_MODEL_FIELDS`."""

    def nbytes(self) -> int:
        """Bytes of the numpy arrays and MuJoCo data this snapshot holds of its own (its memory
        cost to a good approximation; the shared constants are not counted)."""
        total = 0
        for o in _reachable([self.state, self.lab, self.model]):
            if isinstance(o, np.ndarray) and o.base is None and o.flags.writeable:
                total += o.nbytes
            elif isinstance(o, mujoco.MjData):
                total += int(o.nbuffer) + int(o.maxuse_arena)      # MuJoCo's buffer and the arena used
        return total


def _forget(memo: dict[int, Any]) -> None:
    for o in list(memo.values()):
        forget = getattr(o, "forget", None) if getattr(type(o), "snapshot_shared", False) else None
        if forget is not None:
            forget()


_EXTRAS = "__extras__"
"""The key of the extras (objects beside the runner that watch its flight) in a snapshot's state."""


def capture(runner: "Runner", extras: dict[str, Any] | None = None) -> Snapshot:
    """A snapshot of the runner now, and of `extras`: objects beside the runner whose state follows
    the flight (the peg-in-hole referee's watch), copied together with it."""
    state = {k: v for k, v in runner.__dict__.items() if k not in _NOT_STATE}
    if extras:
        state[_EXTRAS] = dict(extras)
    memo = _memo([state], runner)
    _forget(memo)
    model = runner.lab.model
    return Snapshot(k=runner.telemetry.k, t=float(runner.lab.t), state=copy.deepcopy(state, memo),
                    lab=runner.lab.clone(), model={f: getattr(model, f).copy() for f in _MODEL_FIELDS})


def forget_shared(runner: "Runner", extras: dict[str, Any] | None = None) -> None:
    """What `capture` does to the run without the copy: the shared objects forget what they may
    (a recorder without a history calls it at the history's ticks, so that its flight is the one a
    console flying from its snapshots has)."""
    state = {k: v for k, v in runner.__dict__.items() if k not in _NOT_STATE}
    if extras:
        state[_EXTRAS] = dict(extras)
    _forget(_memo([state], runner))


def restore(runner: "Runner", snap: Snapshot, extras: dict[str, Any] | None = None,
            rewind: bool = True) -> tuple[bool, dict[str, Any]]:
    """Bring the runner back to the snapshot's tick (the snapshot stays usable: it is copied again).
    The telemetry must still hold the rows before it (see `Telemetry.rewind`), or, with
    rewind=False, stand at the snapshot's tick already with no row in memory (`Telemetry.start_at`: a snapshot read from
    a recording into a new runner, console/run/snapshot_file.py). `extras`: the
    current objects of the snapshot's extras, whose listeners on the runner are pointed at their
    restored copies. Returns (True when the model's placements changed: the task objects are back
    where they were, redraw them; the restored extras)."""
    if rewind:
        runner.telemetry.rewind(snap.k)
    elif runner.telemetry.k != snap.k:
        raise ValueError(f"restore: the telemetry stands at row {runner.telemetry.k}, the snapshot at {snap.k}")
    model = runner.lab.model
    moved = False
    for f, saved in snap.model.items():
        arr = getattr(model, f)
        if not np.array_equal(arr, saved):
            arr[...] = saved
            moved = True
    runner.lab.copy_state_from(snap.lab)
    old_stats = runner.stats
    memo = _memo([snap.state], runner)
    _forget(memo)
    state = copy.deepcopy(snap.state, memo)
    restored: dict[str, Any] = state.pop(_EXTRAS, {})
    runner.__dict__.update(state)
    # listeners are bound methods (the telemetry's of the statistics, the runner's of the extras):
    # point them at the restored objects
    renamed = {id(old_stats): runner.stats}
    renamed.update({id(o): restored[k] for k, o in (extras or {}).items() if k in restored})
    for listeners in (runner.telemetry.on_block, runner.on_tick):
        for i, fn in enumerate(listeners):
            new = renamed.get(id(getattr(fn, "__self__", None)))
            if new is not None:
                listeners[i] = getattr(new, fn.__name__)
    return moved, restored


@dataclass
class Branch:
    """What `History.branch` did."""

    k: int
    """The tick the runner is at now."""
    from_snapshot: int
    """The tick of the snapshot it restored."""
    ghost_ee: np.ndarray
    """The end-effector positions flown from k on before the branch, world frame [m], (m, 3)."""
    ghost_uav: np.ndarray
    """The UAV positions flown from k on before the branch, world frame [m], (m, 3)."""
    moved: bool = False
    """The task objects moved back (the model's placements changed)."""
    extras: dict[str, Any] = field(default_factory=dict)
    """The history's extras as restored (they replace the ones before the branch)."""


class History:
    """Snapshots of a runner every `every_s` seconds over the last `keep_s` seconds (see the module
    docstring). Call `after_tick()` after each tick (it is cheap between snapshots)."""

    def __init__(self, runner: "Runner", every_s: float = 2.0, keep_s: float = 300.0,
                 extras: dict[str, Any] | None = None) -> None:
        if not every_s > 0 or not keep_s >= every_s:
            raise ValueError(f"history every_s = {every_s}, keep_s = {keep_s}: need 0 < every_s <= keep_s")
        self.runner = runner
        self.extras: dict[str, Any] = dict(extras or {})
        """Objects beside the runner that watch its flight (on_tick listeners with state of their
        own): snapshots copy them with the runner, a branch restores them and keeps their listeners
        during the re-flight."""
        self.every = max(1, int(round(every_s / runner.dt)))
        """Ticks between snapshots."""
        self.keep = max(self.every, int(round(keep_s / runner.dt)))
        """Ticks of history kept."""
        self.snapshots: list[Snapshot] = []
        """Oldest first: one now, then one at every multiple of `every` ticks."""
        self.on_snapshot: list[Any] = []
        """Called with each new snapshot (a recording stores some: console/record/recorder.py)."""
        self._next = runner.telemetry.k
        self.after_tick()

    @property
    def earliest(self) -> int:
        """The oldest tick `branch` can go back to (the current one when there is no snapshot)."""
        return self.snapshots[0].k if self.snapshots else self.runner.telemetry.k

    def after_tick(self) -> None:
        """Take a snapshot when one is due and forget the ones too old to go back to."""
        k = self.runner.telemetry.k
        if k < self._next:
            return
        snap = capture(self.runner, self.extras)
        self.snapshots.append(snap)
        for fn in self.on_snapshot:
            fn(snap)
        self._next = (k // self.every + 1) * self.every
        first = self.runner.telemetry.first_in_memory
        while self.snapshots and (self.snapshots[0].k < k - self.keep
                                  or (self.snapshots[0].k <= first and self.snapshots[0].k > 0)):
            self.snapshots.pop(0)

    def nbytes(self) -> int:
        """The snapshots' own memory [bytes]."""
        return sum(s.nbytes() for s in self.snapshots)

    def branch(self, k: int) -> Branch:
        """Bring the runner back to tick k (see the module docstring). Raises ValueError when k is
        outside [earliest, now]."""
        runner = self.runner
        now = runner.telemetry.k
        if not self.snapshots or not self.earliest <= k <= now:
            raise ValueError(f"history: tick {k} cannot be restored: the history holds ticks "
                             f"[{self.earliest}, {now}]")
        base = [s for s in self.snapshots if s.k <= k][-1]
        tel = runner.telemetry
        ghost_ee = tel.column("ee_pos", k, now) if k < now else np.zeros((0, 3))
        ghost_uav = tel.column("uav_pos", k, now) if k < now else np.zeros((0, 3))
        moved, self.extras = restore(runner, base, self.extras)
        listeners = runner.on_tick[:]
        watching = {id(o) for o in self.extras.values()}
        runner.on_tick[:] = [f for f in listeners if id(getattr(f, "__self__", None)) in watching]
        try:
            while runner.telemetry.k < k and runner.tick():
                pass
        finally:
            runner.on_tick[:] = listeners
        self.snapshots = [s for s in self.snapshots if s.k <= k]
        self._next = (base.k // self.every + 1) * self.every
        return Branch(k=runner.telemetry.k, from_snapshot=base.k, ghost_ee=ghost_ee, ghost_uav=ghost_uav, moved=moved,
                      extras=dict(self.extras))
