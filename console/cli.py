"""The command line: `amc`.

    amc --version                     the installed version
    amc missions                      list the shipped missions
    amc run MISSION [options]         fly one mission headless, write metrics.json + telemetry.npz
    amc run peg-in-hole --trials K --seed S   K peg-in-hole trials on every core (or Ray), summary.json
    amc analyze servo|amplification|workspace|envelope
    amc bench [--json]                speed of the MPC's QP path, each stack's tick against the physics
    amc serve [MISSION] [--host H] [--port P]   the web mission console (viser)
    amc bench-ui [MISSION] [--clients N] [--seconds S]   console load test, headless browsers
    amc replay SESSION [--port P]     play a recorded session (viser's player on 127.0.0.1)
    amc report SESSION [--out DIR]    plots (PNG) and summary.md of a recorded session
    amc train [--stage-seconds S] [--seed N] [--out DIR]   fit the ESN/AR predictor (paper IV-A)
    amc experiments [table3..table7|all] [--quick] [--out DIR] [--seeds N] [--realism P]   tables + figures
    amc campaign FILE [--out DIR] [--executor local|ray] [--resume]   a campaign of trials
    amc campaign serve DIR            the campaign's table, each failure one click from its replay
    amc recording repair SESSION      give a recording cut short by a kill its MCAP summary back
    amc mission schema|docs [--out DIR]   the mission file's JSON Schema, its field list

Every --out names a folder (the files inside have fixed names); an earlier output is never
written over (console/paths.py `fresh_output`: the output goes into FOLDER-2, ... and says so).
Long commands show console/progress.py's display. Help text fits 100 columns.

Exit status: 0 success, 2 invalid input (mission, option, value), 3 run aborted (diverged),
4 run degraded (the supervisor had to hold the arm, or the UAV tilted beyond 30 deg),
5 the run flew but its --record recording failed (metrics.json and telemetry.npz are complete).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import shutil
import signal
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from amc.console.kernels import check_kernels_env, limit_blas_threads, pin_kernels
from amc.console.paths import OutputPathError, fresh_output, prepare_output
from amc.console.progress import Progress, sim_progress

pin_kernels()   # before numpy loads (console.kernels says why); AMC_KERNELS=native opts out

from amc.console.mission.schema import MissionError, load_mission, resolve_mission, shipped_missions  # noqa: E402
from amc.control.predict.esn import ModelFileError  # noqa: E402
from amc.control.validate import ControlConfigError  # noqa: E402

__all__ = ["main"]

DISTRIBUTION = "aerial-manipulation-console"
"""The distribution `amc --version` reports."""

EXIT_OK = 0
EXIT_INVALID = 2
EXIT_ABORTED = 3
EXIT_DEGRADED = 4
EXIT_RECORDING = 5


HELP_WIDTH = 100
"""Widest line of any help text [columns] (narrower on a narrower terminal)."""


class _Formatter(argparse.HelpFormatter):
    """argparse's help, at most HELP_WIDTH wide, never breaking a name at its hyphen (svr-rbf)."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, width=min(HELP_WIDTH, shutil.get_terminal_size((HELP_WIDTH, 24)).columns) - 2)

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return textwrap.fill(" ".join(text.split()), width, initial_indent=indent, subsequent_indent=indent,
                             break_on_hyphens=False)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # argparse exits 2 too; keep one clear line
        self.print_usage(sys.stderr)
        print(f"amc: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INVALID)


def _version() -> str:
    """The installed distribution's version (importlib.metadata)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:    # run from a source tree that was never installed
        return "unknown (not installed)"


def _claim(path: str | Path, option: str = "--out") -> Path:
    """The output folder for `path` (console/paths.py's policy: an earlier output is never written
    over; a suffixed folder is said on stderr). Raises OutputPathError."""
    folder, note = fresh_output(path, option)
    if note:
        print(f"amc: {note}", file=sys.stderr)
    return folder


def _not_a_file(out: str | None, option: str, example: str) -> str | None:
    """The refusal of an --out that names a file (it names a folder: the outputs have fixed names)."""
    if out is not None and Path(out).suffix in (".png", ".svg", ".npz", ".json", ".md"):
        return f"{option} = {out!r}: must be a folder (the output is written as FOLDER/{example})"
    return None


def _file_metrics_start(path: Path) -> float:
    """metrics.start as a mission file gives it (the default 10 s when absent or unreadable)."""
    import tomllib

    try:
        start = tomllib.loads(path.read_text()).get("metrics", {}).get("start", 10.0)
    except (OSError, tomllib.TOMLDecodeError, AttributeError):
        return 10.0
    return float(start) if isinstance(start, (int, float)) else 10.0


def _cmd_missions(args: argparse.Namespace) -> int:
    width = min(HELP_WIDTH, shutil.get_terminal_size((HELP_WIDTH, 24)).columns)
    for name, path in shipped_missions().items():
        try:
            m = load_mission(path)
            head = f"{name:16s} {m.duration:6.0f} s  {m.controller.name:10s} "
            text = m.description
        except MissionError as exc:  # a shipped mission must load; say so rather than hide it
            head, text = f"{name:16s} INVALID: ", str(exc)
        print(textwrap.fill(text, width, initial_indent=head, subsequent_indent=" " * len(head),
                            break_on_hyphens=False))
    return EXIT_OK


def _run_overrides(args: argparse.Namespace) -> list[str] | None:
    """The mission overrides that `amc run`'s options stand for, --set items last; None (after a
    message) for an unknown controller or an invalid mission."""
    from amc.console.registry import controller_names

    # a controller or predictor other than the mission's, chosen on the command line, starts from its
    # own defaults (the mission's own keeps the mission's parameters); --set items (applied after)
    # may still tune it
    overrides: list[str] = []
    if args.controller is not None and args.controller not in controller_names():
        print(f"amc: error: --controller = {args.controller!r}: must be one of {', '.join(controller_names())}",
              file=sys.stderr)
        return None
    if args.controller is not None or args.predictor is not None:
        try:
            plain = load_mission(resolve_mission(args.mission))
        except MissionError as exc:
            print(f"amc: invalid mission: {exc}", file=sys.stderr)
            return None
        if args.controller is not None and args.controller != plain.controller.name:
            overrides += [f'controller.name="{args.controller}"', "controller.params={}"]
        if args.predictor is not None and args.predictor != plain.predictor.name:
            overrides += [f'predictor.name="{args.predictor}"', "predictor.params={}"]
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration={args.duration}")
    return overrides + list(args.set or [])


def _with_metrics_window(duration: float | None, path: Path, overrides: list[str]) -> list[str]:
    """`overrides`, plus a metrics.start for a run shortened by --duration to or below the file's
    start (a quarter of the run), unless --set gives one."""
    if duration is not None and not any(o.startswith("metrics.start=") for o in overrides):
        # a shortened run keeps a metrics window: the file's start, or a quarter of the run
        start = _file_metrics_start(path)
        if start >= duration:
            return overrides + [f"metrics.start={0.25 * duration}"]
    return overrides


def _cmd_run(args: argparse.Namespace) -> int:
    from amc.console.run.runner import Runner, write_metrics

    overrides = _run_overrides(args)
    if overrides is None:
        return EXIT_INVALID
    try:
        path = resolve_mission(args.mission)
        overrides = _with_metrics_window(args.duration, path, overrides)
        mission = load_mission(path, overrides)
        if args.trials is not None:
            return _cmd_trials(args, path, overrides, mission)
        runner = Runner(mission)
    except (MissionError, ControlConfigError, ModelFileError) as exc:  # also a controller's own check, a model file
        print(f"amc: invalid mission: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        out = _claim(args.out or Path("runs") / f"{mission.name}-{runner.controller_name}-seed{mission.seed}")
        record = _claim(args.record, "--record") if args.record else None
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    result = _fly(args, runner, record)
    write_metrics(result.metrics, out / "metrics.json")
    result.telemetry.save(out / "telemetry.npz")
    code = _print_run_summary(result.metrics, out)
    if code == EXIT_OK and "recording_error" in result.metrics:
        print(f"amc: the run flew, but its recording failed: {result.metrics['recording_error']} "
              f"(metrics.json and telemetry.npz in {out} are complete)", file=sys.stderr)
        return EXIT_RECORDING
    return code


def _fly(args: argparse.Namespace, runner: Any, record: Path | None) -> Any:
    """Fly `runner` to its end (or to Ctrl-C / a stop signal: what was flown is kept), recorded into
    `record` if given; the peg-in-hole referee's verdict joins the metrics. Returns the RunResult."""
    from amc.console.run.runner import RunResult
    from amc.console.studies.trials import attach_task

    task = attach_task(runner)      # the peg-in-hole referee, when the scene has the task objects
    # after the referee: the recorder's snapshots copy its watch as of the tick just flown
    recorder = (_start_recording(record, runner, task, snapshots=args.snapshots)
                if record is not None else None)
    shown = None if args.quiet else sim_progress(runner.mission.name, runner.mission.duration)
    t0 = time.perf_counter()
    try:
        with _stops_between_ticks() as check:
            def progress(t: float, duration: float) -> None:    # called between two ticks
                check()
                if shown is not None:
                    shown(t, duration)
            result = runner.run(progress)
    except KeyboardInterrupt as exc:    # Ctrl-C, or SIGTERM / SIGHUP (Stopped): keep what was flown
        runner.abort(_stop_reason(exc))
        result = None
    if result is None:
        result = RunResult(runner.metrics(time.perf_counter() - t0), runner.telemetry)
    if task is not None:
        result.metrics["task"] = task.task()
    if recorder is not None:
        error = _stop_recording(recorder, result.metrics)
        if error:
            result.metrics["recording_error"] = error
    return result


def _print_run_summary(m: dict[str, Any], out: Path) -> int:
    """Print a run's one-line summary; EXIT_ABORTED (with the reason) for a run that did not end ok."""
    ee, uav = m["ee_mm"], m["uav_mm"]
    line = (f"{m['mission']} [{m['controller']}, seed {m['seed']}] {m['status']}: "
            f"EE kappa/mu/sigma {ee['kappa']:.1f}/{ee['mu']:.1f}/{ee['sigma']:.1f} mm, "
            f"UAV {uav['kappa']:.1f}/{uav['mu']:.1f}/{uav['sigma']:.1f} mm, "
            f"{m['sim_time_s']:.1f} s sim at {m['realtime_factor']:.1f}x real time -> {out}")
    if m["status"] != "ok":
        print(line + f"  ({m.get('reason', '')})")
        return EXIT_DEGRADED if m["status"] == "degraded" else EXIT_ABORTED
    print(line)
    return EXIT_OK


def _cmd_trials(args: argparse.Namespace, path: Path, overrides: list[str], mission: Any) -> int:
    """`amc run MISSION --trials K [--seed S]`: K peg-in-hole trials, seeds S..S+K-1, through the
    executor (--executor, --workers, --address)."""
    import mujoco

    from amc.assets import asset_path
    from amc.console.studies.trials import format_table, run_trials, trial_progress
    from amc.sim.task import TaskGeometry

    if args.trials < 1:
        print(f"amc: error: --trials = {args.trials}: must be at least 1", file=sys.stderr)
        return EXIT_INVALID
    if TaskGeometry.of(mujoco.MjModel.from_xml_path(str(asset_path(mission.scene)))) is None:
        print(f"amc: error: --trials: mission {mission.name!r} has no peg-in-hole task (scene {mission.scene})",
              file=sys.stderr)
        return EXIT_INVALID
    seed = mission.seed
    base = [o for o in overrides if not o.startswith("seed=")]
    try:
        out = _claim(args.out or Path("runs") / f"{mission.name}-{mission.controller.name}-"
                     f"{mission.predictor.name}-trials{args.trials}-seed{seed}")
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        executor = _executor(args)
    except ValueError as exc:       # ExecutorError: names the option and what is allowed
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    with executor:
        summary = run_trials(path, args.trials, seed, out, base, executor=executor,
                             progress=None if args.quiet else trial_progress(args.trials))
    print(format_table(summary))
    print(f"-> {out}/summary.json")
    return EXIT_OK


def _executor(args: argparse.Namespace, isolate: bool = False) -> Any:
    """The executor --executor/--workers/--address name (console/studies/executor.py); raises
    ExecutorError (a ValueError naming the option)."""
    from amc.console.studies.executor import make_executor

    return make_executor(args.executor, args.workers, args.address, isolate=isolate)


def _add_executor_options(p: Any, what: str) -> None:
    """--executor, --workers, --address of a command that runs `what` through the executor."""
    from amc.console.studies.executor import EXECUTORS

    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help=f"where {what} run: local worker processes (default) or a Ray cluster (needs the "
                        "cluster extra: pip install '.[cluster]')")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local: worker processes (default: every core); ray without --address: the local "
                        "instance's CPUs")
    p.add_argument("--address", metavar="HOST:PORT",
                   help="ray: the cluster to join (`ray start --head` prints it; default: start a local instance)")


def _start_recording(folder: Path, runner: Any, task: Any = None, snapshots: bool = False) -> Any:
    """A SessionRecorder on the runner (with `snapshots`: storing the flight's snapshots, which
    leaves the flight's last bits to differ from an unrecorded one); a failure is printed and the
    run goes on."""
    from amc.console.record.recorder import SessionRecorder

    rec = SessionRecorder(on_error=lambda msg: print(f"amc: recording failed: {msg}", file=sys.stderr, flush=True),
                          snapshots=snapshots)
    rec.start(folder, runner, extras={"task": task} if task is not None else None)
    return rec


def _stop_recording(rec: Any, metrics: dict[str, Any]) -> str:
    """Finish the recording; returns its error ("" if it is complete)."""
    try:
        folder = rec.stop(metrics)
    except KeyboardInterrupt:   # a second Ctrl-C: the telemetry is readable up to its last flush
        print("amc: recording interrupted while finishing", file=sys.stderr)
        return "interrupted while finishing (amc recording repair makes the file standard)"
    if rec.error is None:
        print(f"recording: {folder} ({rec.rows} ticks)", file=sys.stderr)
        return ""
    return str(rec.error)


def _cmd_replay(args: argparse.Namespace) -> int:
    from amc.console.record.replay import serve_replay

    try:
        if args.at is not None and not (math.isfinite(args.at) and args.at >= 0.0):
            print(f"amc: error: --at = {args.at!r}: must be a time >= 0 s into the recording", file=sys.stderr)
            return EXIT_INVALID
        serve_replay(args.session, port=args.port, at=args.at)
    except (OSError, ValueError) as exc:
        print(f"amc: error: replay {args.session!r}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from amc.console.record.report import write_report

    if not (Path(args.session) / "telemetry.mcap").is_file():
        print(f"amc: error: report {args.session!r}: no telemetry.mcap (not a session folder?)", file=sys.stderr)
        return EXIT_INVALID
    try:
        summary = write_report(args.session, _claim(args.out or Path(args.session) / "report"))
    except (OSError, ValueError) as exc:
        print(f"amc: error: report {args.session!r}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    print(f"report: {summary}")
    return EXIT_OK


def _cmd_analyze(args: argparse.Namespace) -> int:
    if not 1 <= args.samples <= 1_000_000:
        print(f"amc: error: --samples = {args.samples}: must be an integer in [1, 1000000]", file=sys.stderr)
        return EXIT_INVALID
    if args.what == "servo":
        from amc.sim.servo_id import measure_bandwidth

        print(measure_bandwidth().table())
        return EXIT_OK
    if args.what == "amplification":
        from amc.console.studies.analysis import amplification, write_amplification_plot

        refused = _not_a_file(args.out, "--out", "amplification.png")
        if refused:
            print(f"amc: error: {refused}", file=sys.stderr)
            return EXIT_INVALID
        try:
            folder = _claim(args.out or Path("runs") / "amplification")
        except OutputPathError as exc:
            print(f"amc: error: {exc}", file=sys.stderr)
            return EXIT_INVALID
        res = amplification(n=args.samples)
        print(res.table())
        out = folder / "amplification.png"
        print("plot: " + ", ".join(str(f) for f in write_amplification_plot(res, out)))
        return EXIT_OK
    if args.what == "workspace":
        from amc.console.mission.workspace import compute_workspace, workspace_summary

        t0 = time.perf_counter()
        ws = compute_workspace(n=args.samples)
        print(workspace_summary(ws))
        print(f"({time.perf_counter() - t0:.2f} s, cached after the first call)")
        return EXIT_OK
    if args.what == "envelope":
        return _analyze_envelope(args)
    if args.what == "loop":
        return _analyze_loop(args)
    print(f"amc: error: analyze {args.what!r}: must be one of servo, amplification, workspace, envelope, loop",
          file=sys.stderr)
    return EXIT_INVALID


def _analyze_envelope(args: argparse.Namespace) -> int:
    """`amc analyze envelope`: fly the operator fields' grids, print and write the stable ranges."""
    from amc.console.studies.envelope import FIELDS, format_table, sweep, write
    from amc.console.studies.trials import WORKERS

    known = {f.path.rsplit(".", 1)[-1]: f for f in FIELDS} | {f.path: f for f in FIELDS}
    names = args.field or []
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"amc: error: --field = {unknown[0]!r}: must be one of {', '.join(f.path for f in FIELDS)}",
              file=sys.stderr)
        return EXIT_INVALID
    if not 1.0 <= args.duration <= 600.0:
        print(f"amc: error: --duration = {args.duration:g}: must be in [1, 600] s", file=sys.stderr)
        return EXIT_INVALID
    fields = [known[n] for n in names] if names else list(FIELDS)
    refused = _not_a_file(args.out, "--out", "envelope.md")
    if refused:
        print(f"amc: error: {refused}", file=sys.stderr)
        return EXIT_INVALID
    try:
        folder = Path(args.out or Path("runs") / "envelope")
        # --resume: the folder of an interrupted sweep, as it is (its flights.jsonl is kept)
        out = prepare_output(folder, "--out") if args.resume else _claim(folder)
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if args.workers is not None and not 1 <= args.workers <= 64:
        print(f"amc: error: --workers = {args.workers}: must be an integer in [1, 64]", file=sys.stderr)
        return EXIT_INVALID
    bar = Progress("envelope", 1, "flights", items=True, quiet=args.quiet)
    try:
        with bar:
            results = sweep(fields, duration=args.duration, workers=args.workers or WORKERS, progress=bar,
                            log=out / "flights.jsonl")
    except KeyboardInterrupt as exc:        # Ctrl-C, SIGTERM, SIGHUP: the flights so far are in the log
        print(f"amc: {_stop_reason(exc)}; the flights so far are in {out / 'flights.jsonl'}: "
              f"`amc analyze envelope ... --out {out} --resume` continues", file=sys.stderr)
        return EXIT_ABORTED
    write(results, out)
    print(format_table(results))
    print(f"envelope: {out / 'envelope.md'}, {out / 'envelope.json'}")
    return EXIT_OK


def _analyze_loop(args: argparse.Namespace) -> int:
    """`amc analyze loop`: measure the eq. 28 correction loop in flight and print its critical gain."""
    import json

    from amc.console.paths import atomic_file
    from amc.console.studies.loop import format_loop, identify
    from amc.console.studies.trials import WORKERS

    mission = args.mission or "setpoint"
    refused = _not_a_file(args.out, "--out", "loop.json")
    if refused:
        print(f"amc: error: {refused}", file=sys.stderr)
        return EXIT_INVALID
    try:
        load_mission(resolve_mission(mission), [*(args.set or []), "envelope=false"])
        out = _claim(args.out) if args.out else None
    except (MissionError, OutputPathError) as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        res = identify(mission, overrides=args.set or [], workers=args.workers or WORKERS)
    except RuntimeError as exc:
        print(f"amc: {exc}", file=sys.stderr)
        return EXIT_ABORTED
    print(format_loop(res))
    if out is not None:
        doc = {"mission": mission, "overrides": args.set or [], "freqs_hz": res.freqs.tolist(),
               "P_real": res.P.real.tolist(), "P_imag": res.P.imag.tolist(), "dt": res.dt,
               "correction_lead_s": res.lead, "critical_varsigma": res.critical_varsigma,
               "critical_hz": res.critical_hz, "critical_joint": res.critical_joint + 1,
               "plain_critical_varsigma": res.plain_varsigma, "plain_critical_hz": res.plain_hz}
        with atomic_file(out / "loop.json") as f:
            f.write((json.dumps(doc, indent=1) + "\n").encode())
        print(f"loop: {out / 'loop.json'}")
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    import json

    from amc.console.run.runner import json_safe
    from amc.console.studies.bench import format_bench, run_bench

    if not (math.isfinite(args.seconds) and 0.05 <= args.seconds <= 60.0):
        print(f"amc: error: --seconds = {args.seconds!r}: must be a number in [0.05, 60] s", file=sys.stderr)
        return EXIT_INVALID
    b = run_bench(seconds=args.seconds)
    print(json.dumps(json_safe(b)) if args.json else format_bench(b))
    return EXIT_OK


def _cmd_serve(args: argparse.Namespace) -> int:
    from amc.console.web.app import serve
    from amc.console.web.server import ConsoleError

    try:
        serve(args.mission, host=args.host, port=args.port, fly_from=args.fly_from, at=args.at)
    except MissionError as exc:
        print(f"amc: invalid mission: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except ConsoleError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


def _cmd_bench_ui(args: argparse.Namespace) -> int:
    from amc.console.web.bench_ui import bench_ui

    if not 1 <= args.clients <= 16:
        print(f"amc: error: --clients = {args.clients}: must be an integer in [1, 16]", file=sys.stderr)
        return EXIT_INVALID
    if not (math.isfinite(args.seconds) and 1.0 <= args.seconds <= 3600.0):
        print(f"amc: error: --seconds = {args.seconds!r}: must be a number in [1, 3600] s", file=sys.stderr)
        return EXIT_INVALID
    try:
        bench_ui(args.mission, clients=args.clients, seconds=args.seconds, controller=args.controller,
                 predictor=args.predictor, in_process=args.in_process)
    except (MissionError, ControlConfigError) as exc:
        print(f"amc: invalid mission: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


def _cmd_train(args: argparse.Namespace) -> int:
    from amc.console.studies.train import main_train

    return main_train(stage_seconds=args.stage_seconds, seed=args.seed, out=args.out, data=args.data, quiet=args.quiet)


def _cmd_experiments(args: argparse.Namespace) -> int:
    from amc.console.studies.experiments import main_experiments

    return main_experiments(args.which, quick=args.quick, out=args.out, seeds=args.seeds, executor=args.executor,
                            workers=args.workers, address=args.address, realism=args.realism)


def _controllers() -> str:
    """The controller names, for help texts."""
    from amc.console.registry import controller_names

    return ", ".join(controller_names())


def _predictors() -> str:
    """The predictor names, for help texts (the scikit-learn ones too, installed or not)."""
    from amc.console.registry import predictor_names
    from amc.control.predict.learned import LEARNED_PREDICTORS

    return ", ".join(predictor_names() + [n for n in LEARNED_PREDICTORS if n not in predictor_names()])


def _add_run_parser(sub: Any) -> None:
    """The sub-command parser of `amc run`."""
    r = sub.add_parser("run", help="fly one mission headless")
    r.add_argument("mission", help="a shipped mission name (see `amc missions`) or a TOML file")
    r.add_argument("--controller", metavar="NAME",
                   help=f"arm controller, overrides the mission's: one of {_controllers()}")
    r.add_argument("--predictor", metavar="NAME",
                   help=f"UAV motion predictor, overrides the mission's: one of {_predictors()} ('oracle' is "
                        "non-causal, for analysis only; gpr and svr-* need scikit-learn)")
    r.add_argument("--seed", type=int, metavar="N", help="random seed (overrides the mission's)")
    r.add_argument("--duration", type=float, metavar="S", help="simulated duration [s] (overrides the mission's)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a mission field, e.g. --set autopilot.kp_xy=5 (repeatable)")
    r.add_argument("--out", metavar="DIR", help="output folder: metrics.json, telemetry.npz (default "
                                                "runs/<mission>-<controller>-seed<N>; with --trials, each trial's "
                                                "seed<N>/ and summary.json)")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--record", metavar="DIR",
                   help="also record the session into folder DIR: mission.toml, metrics.json, telemetry.mcap, "
                        "scene.viser")
    r.add_argument("--snapshots", action="store_true",
                   help="with --record: also store the flight's exact state every 4.1 s (snapshots/), so that "
                        "`amc replay DIR` can fly on from any moment; each snapshot clears the QP's warm start, "
                        "so the flight then differs from an unrecorded one in its last bits")
    r.add_argument("--trials", type=int, metavar="K",
                   help="peg-in-hole missions: run K trials with seeds S..S+K-1 (S = --seed or the mission's) "
                        "through the executor; writes each trial's metrics.json and summary.json")
    _add_executor_options(r, "the --trials")
    r.set_defaults(func=_cmd_run)


def _cmd_campaign(args: argparse.Namespace) -> int:
    """`amc campaign FILE | serve DIR | schema`."""
    if args.target == "schema":
        from amc.console.studies.campaign_file import schema_text

        sys.stdout.write(schema_text())
        return EXIT_OK
    if args.target == "serve":
        return _campaign_serve(args)
    if args.folder is not None:
        print(f"amc: error: campaign {args.target!r} {args.folder!r}: one campaign file (serve takes a folder)",
              file=sys.stderr)
        return EXIT_INVALID
    from amc.console.studies.campaign import CampaignFolderError, run_campaign
    from amc.console.studies.campaign_file import CampaignError, load_campaign

    try:
        campaign = load_campaign(args.target)
    except (CampaignError, MissionError, ControlConfigError) as exc:
        print(f"amc: invalid campaign: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        executor = _executor(args, isolate=True)
    except ValueError as exc:       # ExecutorError: names the option and what is allowed
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    with executor:
        try:
            folder = Path(args.out or Path("runs") / f"campaign-{campaign.name}")
            out = prepare_output(folder, "--out") if args.resume else _claim(folder)
        except OutputPathError as exc:
            print(f"amc: error: {exc}", file=sys.stderr)
            return EXIT_INVALID
        print(f"amc campaign {campaign.name}: {campaign.trials} trials ({len(campaign.conditions)} conditions x "
              f"{len(campaign.seeds)} seeds) on {executor.describe()} -> {out}", file=sys.stderr)
        bar = Progress("campaign", campaign.trials, "trials", items=True, quiet=args.quiet)
        try:
            with bar:
                summary = run_campaign(campaign, out, executor, resume=args.resume, progress=bar)
        except CampaignFolderError as exc:
            print(f"amc: error: {exc}", file=sys.stderr)
            return EXIT_INVALID
        except KeyboardInterrupt as exc:    # Ctrl-C, SIGTERM, SIGHUP: the index and a partial summary are kept
            print(f"amc: {_stop_reason(exc)}; the trials so far are in {out / 'index.jsonl'} and "
                  f"{out / 'summary.json'}: `amc campaign {args.target} --out {out} --resume` continues",
                  file=sys.stderr)
            return EXIT_ABORTED
    print((out / "table.md").read_text())
    run = summary["run"]
    print(f"-> {out}/summary.json, table.md, table.csv{', ' + ', '.join(summary['plots']) if summary['plots'] else ''}"
          f" ({run['wall_s']:.0f} s wall, {run['trials_flown_now']} trials flown on {run['executor']})")
    if not summary["complete"]:
        print(f"amc: {summary['trials_lost']} trial(s) lost (crashed or timed out on every try): "
              f"`amc campaign {args.target} --out {out} --resume` tries them again", file=sys.stderr)
    return EXIT_OK


def _campaign_serve(args: argparse.Namespace) -> int:
    """`amc campaign serve DIR`: the campaign's table in a viser app, each failure one click from its replay."""
    from amc.console.web.campaign_app import CampaignAppError, serve_campaign

    if args.folder is None:
        print("amc: error: campaign serve: give the campaign's folder (amc campaign serve DIR)", file=sys.stderr)
        return EXIT_INVALID
    try:
        serve_campaign(args.folder, host=args.host, port=args.port)
    except CampaignAppError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


def _add_campaign_parser(sub: Any) -> None:
    """The sub-command parser of `amc campaign`."""
    c = sub.add_parser("campaign", help="a campaign of trials (missions x settings x seeds), its served table",
                       description="amc campaign FILE: fly every trial of a campaign file; amc campaign serve DIR: "
                                   "its table in the browser, each failed trial one click from its replay; amc "
                                   "campaign schema: the campaign file's JSON Schema.")
    c.add_argument("target", metavar="FILE|serve|schema", help="a campaign file (TOML; assets/campaigns/ has two), "
                                                               "or serve, or schema")
    c.add_argument("folder", nargs="?", metavar="DIR", help="serve: the campaign's folder")
    c.add_argument("--out", metavar="DIR", help="output folder: trials/<id>/, index.jsonl, summary.json, table.md, "
                                                "table.csv, plot_*.png (default runs/campaign-<name>)")
    c.add_argument("--resume", action="store_true",
                   help="continue the campaign in --out: the trials in its index.jsonl are not flown again")
    c.add_argument("--quiet", action="store_true", help="no progress display")
    _add_executor_options(c, "the trials")
    c.add_argument("--host", default="127.0.0.1", help="serve: address to bind (default 127.0.0.1)")
    c.add_argument("--port", type=int, default=8090, help="serve: port (default 8090)")
    c.set_defaults(func=_cmd_campaign)


def _add_replay_parser(sub: Any) -> None:
    """The sub-command parser of `amc replay`."""
    rp = sub.add_parser("replay", help="play a recorded session's scene.viser in the browser (serves 127.0.0.1)")
    rp.add_argument("session", help="a session folder (from --record or the console) or a .viser file")
    rp.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    rp.add_argument("--at", type=float, metavar="T", help="open the recording at T seconds (paused there)")
    rp.set_defaults(func=_cmd_replay)


def _add_report_parser(sub: Any) -> None:
    """The sub-command parser of `amc report`."""
    rr = sub.add_parser("report", help="PNG plots and a Markdown summary of a recorded session")
    rr.add_argument("session", help="a session folder")
    rr.add_argument("--out", metavar="DIR", help="output folder: PNG plots, summary.md (default SESSION/report)")
    rr.set_defaults(func=_cmd_report)


def _cmd_recording(args: argparse.Namespace) -> int:
    from amc.console.record.repair import RepairError, repair_recording

    try:
        res = repair_recording(args.session)
    except (RepairError, OSError) as exc:
        print(f"amc: error: recording repair: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not res.repaired:
        print(f"{res.path}: complete already (it has its summary); nothing to do")
        return EXIT_OK
    kept = ", ".join(f"{t} {n}" for t, n in sorted(res.messages.items()))
    print(f"{res.path}: repaired ({sum(res.messages.values())} messages: {kept}); the cut-short original is "
          f"{res.backup}" + (f"; it ended with {res.cut}" if res.cut else ""))
    return EXIT_OK


def _cmd_mission(args: argparse.Namespace) -> int:
    """`amc mission schema|docs`: the mission file's JSON Schema, or its Markdown field list, on
    stdout or as OUT/mission.schema.json / OUT/missions.md."""
    from amc.console.mission.describe import SCHEMA_FILE, docs_markdown, schema_text

    text, name = (schema_text(), SCHEMA_FILE) if args.what == "schema" else (docs_markdown(), "missions.md")
    if args.out is None:
        sys.stdout.write(text)
        return EXIT_OK
    refused = _not_a_file(args.out, "--out", name)
    if refused:
        print(f"amc: error: {refused}", file=sys.stderr)
        return EXIT_INVALID
    try:
        path = _claim(args.out) / name
    except OutputPathError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    path.write_text(text)
    print(f"{args.what}: {path}")
    return EXIT_OK


def _add_mission_parser(sub: Any) -> None:
    """The sub-command parser of `amc mission`."""
    mi = sub.add_parser("mission", help="the mission file's JSON Schema or its documented field list")
    mi.add_argument("what", choices=["schema", "docs"],
                    help="schema: JSON Schema (draft 2020-12) of a mission file, as shipped in "
                         "assets/mission.schema.json; docs: every field with its unit, default and range "
                         "(docs/missions.md)")
    mi.add_argument("--out", metavar="DIR", help="output folder: mission.schema.json or missions.md "
                                                 "(default: print to stdout)")
    mi.set_defaults(func=_cmd_mission)


def _add_recording_parser(sub: Any) -> None:
    """The sub-command parser of `amc recording`."""
    rc = sub.add_parser("recording", help="maintenance of session recordings")
    rc.add_argument("action", choices=["repair"],
                    help="repair: give a telemetry.mcap cut short by a kill its summary back (the original is kept)")
    rc.add_argument("session", help="the recording's folder (or its telemetry.mcap)")
    rc.set_defaults(func=_cmd_recording)


def _envelope_fields() -> str:
    """The fields `amc analyze envelope` sweeps, for its help text."""
    from amc.console.studies.envelope import FIELDS

    return ", ".join(dict.fromkeys(f.path for f in FIELDS))


def _add_analyze_parser(sub: Any) -> None:
    """The sub-command parser of `amc analyze`."""
    a = sub.add_parser("analyze", help="analyses of the model")
    a.add_argument("what", choices=["servo", "amplification", "workspace", "envelope", "loop"],
                   help="servo: position-loop bandwidth; amplification: Section III-C error ranges (+ PNG); "
                        "workspace: reachable workspace and the MPC's safe region; envelope: the operator "
                        "fields' stable ranges, by flying the shipped missions over a grid of each; loop: the "
                        "eq. 28 correction loop measured in flight (4 injection flights) and its critical gain")
    a.add_argument("--samples", type=int, default=20000, help="samples for amplification / workspace")
    a.add_argument("--out", metavar="DIR", help="output folder: amplification.png (default runs/amplification), "
                                                "envelope.md, envelope.json and flights.jsonl (default runs/envelope), "
                                                "loop.json (default: none)")
    a.add_argument("--field", action="append", metavar="NAME",
                   help=f"envelope: sweep only this field, one of {_envelope_fields()} (repeatable; the last part "
                        "of its path is enough: varsigma)")
    a.add_argument("--duration", type=float, default=20.0, help="envelope: seconds per flight (default 20)")
    a.add_argument("--workers", type=int, default=None, help="envelope: worker processes (default: the trials')")
    a.add_argument("--quiet", action="store_true", help="envelope: no progress bar")
    a.add_argument("--resume", action="store_true",
                   help="envelope: continue the sweep in --out (its flights.jsonl: flights already flown are "
                        "not flown again)")
    a.add_argument("--mission", help="loop: the mission flown (default setpoint)")
    a.add_argument("--set", action="append", metavar="PATH=VALUE", help="loop: a mission override (repeatable)")
    a.set_defaults(func=_cmd_analyze)


def _add_bench_parser(sub: Any) -> None:
    """The sub-command parser of `amc bench`."""
    b = sub.add_parser("bench", help="speed: MPC QP backends on logged problems, each stack's tick / physics ratio")
    b.add_argument("--seconds", type=float, default=4.0, help="seconds of the ellipse run to log problems from")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=_cmd_bench)


def _add_serve_parser(sub: Any) -> None:
    """The sub-command parser of `amc serve`."""
    sv = sub.add_parser("serve", help="the web mission console (binds 127.0.0.1 unless --host is given)")
    sv.add_argument("mission", nargs="?", default="setpoint", help="a shipped mission name or a TOML file")
    sv.add_argument("--host", default="127.0.0.1",
                    help="address to bind (default 127.0.0.1; any other has no authentication: a warning is printed)")
    sv.add_argument("--port", type=int, default=8080, help="port (default 8080; a busy port is an error)")
    sv.add_argument("--fly-from", metavar="RECORDING", help="start paused at a moment of a recording that carries "
                    "snapshots (its mission, not MISSION); Start flies on from there")
    sv.add_argument("--at", type=float, default=0.0, metavar="T",
                    help="with --fly-from: the recording's flight time to start at [s] (default 0)")
    sv.set_defaults(func=_cmd_serve)


def _add_bench_ui_parser(sub: Any) -> None:
    """The sub-command parser of `amc bench-ui`."""
    bu = sub.add_parser("bench-ui", help="console load test: headless Chromium browsers watch a flight")
    bu.add_argument("mission", nargs="?", default="setpoint", help="a shipped mission name or a TOML file")
    bu.add_argument("--clients", type=int, default=3, help="browsers to connect (default 3)")
    bu.add_argument("--seconds", type=float, default=60.0, help="wall seconds of flight (default 60)")
    bu.add_argument("--controller", default="mpc", metavar="NAME",
                    help=f"controller to fly with: one of {_controllers()} (default mpc)")
    bu.add_argument("--predictor", default="esn-rls", metavar="NAME",
                    help=f"predictor: one of {_predictors()} (default esn-rls: the full proposed stack)")
    bu.add_argument("--in-process", action="store_true",
                    help="run the simulation as a thread of the web process (as before its own process), to compare")
    bu.set_defaults(func=_cmd_bench_ui)


def _add_train_parser(sub: Any) -> None:
    """The sub-command parser of `amc train`."""
    tr = sub.add_parser("train", help="collect circle flights, fit the ESN/AR predictor model, print MAE tables")
    tr.add_argument("--stage-seconds", type=float, default=30.0,
                    help="seconds per angular-rate stage over both planes (default 30; the paper's is 120)")
    tr.add_argument("--seed", type=int, default=0, help="sim and reservoir seed (default 0)")
    tr.add_argument("--out", metavar="DIR",
                    help="output folder: model.npz (default runs/train-stage<S>-seed<N>; the installed package is "
                         "never written); fly it with --set predictor.params.model_path=DIR/model.npz")
    tr.add_argument("--data", metavar="FILE", help="npz of recorded flights: reused if it exists, else written")
    tr.add_argument("--quiet", action="store_true", help="no progress display")
    tr.set_defaults(func=_cmd_train)


def _add_experiments_parser(sub: Any) -> None:
    """The sub-command parser of `amc experiments`."""
    ex = sub.add_parser("experiments", help="regenerate the paper's Tables III-VII and Figs. 6-8 (Markdown, CSV, PNG)")
    ex.add_argument("which", nargs="?", default="all",
                    choices=["table3", "table4", "table5", "table6", "table7", "all"], help="which table (default all)")
    ex.add_argument("--quick", action="store_true",
                    help="short runs, 2 seeds, the shipped model without training (3-5 min instead of about 14)")
    ex.add_argument("--out", metavar="DIR", help="output folder: tables (Markdown, CSV), figures, experiments.md, "
                                                 "results.json (default runs/experiments or runs/experiments-quick)")
    ex.add_argument("--seeds", type=int, help="seeds per Table VI/VII cell (default 3; --quick: 2)")
    _add_executor_options(ex, "Table VI's flights")
    ex.add_argument("--realism", choices=["ideal", "paper"], default="ideal",
                    help="the lab's realism profile of the Table VI/VII flights (lab.realism; default ideal)")
    ex.set_defaults(func=_cmd_experiments)


def build_parser() -> argparse.ArgumentParser:
    """The `amc` argument parser."""
    p = _Parser(prog="amc", description="Aerial manipulation mission console (simulation).",
                epilog="Every --out names a folder; an earlier output there is never overwritten (the output goes "
                       "into FOLDER-2, FOLDER-3, ... instead). Exit status: 0 ok, 2 invalid input, 3 aborted, "
                       "4 degraded, 5 recording failed.")
    p.add_argument("--version", action="version", version=f"amc {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    sub.add_parser("missions", help="list the shipped missions").set_defaults(func=_cmd_missions)
    for add in (_add_run_parser, _add_campaign_parser, _add_replay_parser, _add_report_parser, _add_analyze_parser, _add_bench_parser,
                _add_serve_parser, _add_bench_ui_parser, _add_train_parser, _add_experiments_parser,
                _add_recording_parser, _add_mission_parser):
        add(sub)
    return p


class Stopped(KeyboardInterrupt):
    """A stop signal other than Ctrl-C (SIGTERM: kill, systemd, docker stop; SIGHUP: a closed
    terminal), raised where the program is, so that it ends as Ctrl-C does: nothing lost."""

    def __init__(self, signame: str) -> None:
        super().__init__(signame)
        self.signame = signame


def _stop_reason(exc: BaseException) -> str:
    return f"stopped by {exc.signame}" if isinstance(exc, Stopped) else "interrupted by the user"


def _raise_stopped(signum: int, frame: Any) -> None:
    raise Stopped(signal.Signals(signum).name)


@contextlib.contextmanager
def _stops_between_ticks() -> Iterator[Callable[[], None]]:
    """While a flight runs, Ctrl-C, SIGTERM and SIGHUP are taken between two ticks instead of
    wherever the interpreter is: raised between two of the recorder's appends to its scene-frame
    lists, an interrupt left them of unequal lengths, the writer failed on them (IndexError) and
    the recording stayed unfinished. Yields the check that raises what arrived (KeyboardInterrupt, or Stopped); a
    second signal before the check raises at once (an operator who insists). A signal that was
    ignored stays ignored; off the main thread nothing changes."""
    pending: list[KeyboardInterrupt] = []

    def take(signum: int, frame: Any) -> None:
        exc = KeyboardInterrupt() if signum == signal.SIGINT else Stopped(signal.Signals(signum).name)
        if pending:
            raise exc
        pending.append(exc)

    def check() -> None:
        if pending:
            raise pending[0]

    if threading.current_thread() is not threading.main_thread():
        yield check
        return
    old = {}
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) is not signal.SIG_IGN:
            old[s] = signal.signal(s, take)
    try:
        yield check
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `amc` console script. SIGTERM and SIGHUP stop a command as Ctrl-C does
    (a run writes metrics.json with status aborted and the reason, a recording is finished)."""
    args = build_parser().parse_args(argv)
    try:
        check_kernels_env()
        limit_blas_threads()
    except ValueError as exc:
        print(f"amc: error: {exc}", file=sys.stderr)
        return 2
    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _raise_stopped) for s in (signal.SIGTERM, signal.SIGHUP)} if main_thread else {}
    try:
        return int(args.func(args))
    except KeyboardInterrupt as exc:    # a command without its own handling: say why it ended
        print(f"amc: {_stop_reason(exc)}", file=sys.stderr)
        return EXIT_ABORTED
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    raise SystemExit(main())
