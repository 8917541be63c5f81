"""The ``rpdmp`` command line: serve, fit, rollout, info, teach, replay.

Every command has ``--help``. Bad input (a missing file, a file that is no usable MCAP, a
model the library refuses, an unsafe bind address) ends with one line on stderr and exit
code 2; results go to stdout.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import math
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

logger = logging.getLogger("rpdmp.cli")

EXIT_BAD_INPUT = 2
#: A replay that ran but did not do its task (stopped, lost the knob, turned nothing).
EXIT_TASK_FAILED = 1
SCENES = ("drill", "saw", "free")


class Progress:
    """One self-overwriting line of progress on stderr, at most every ``every`` s (default
    0.5 s; plain lines every 5 s when stderr is no terminal); :meth:`done` ends it."""

    def __init__(self, label: str, every: float | None = None) -> None:
        self.label = label
        self.tty = sys.stderr.isatty()
        self.every = (0.5 if self.tty else 5.0) if every is None else every
        self._last = -math.inf
        self._shown = False

    def __call__(self, text: str) -> None:
        import time

        now = time.monotonic()
        if now - self._last < self.every:
            return
        self._last = now
        self._shown = True
        if self.tty:
            sys.stderr.write(f"\r{self.label}: {text}\x1b[K")
        else:
            sys.stderr.write(f"{self.label}: {text}\n")
        sys.stderr.flush()

    def done(self, text: str) -> None:
        end = "\r" if self.tty and self._shown else ""
        sys.stderr.write(f"{end}{self.label}: {text}" + ("\x1b[K\n" if end else "\n"))
        sys.stderr.flush()


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (usage stays available through --help)."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def _write_bytes(path: Path, data: bytes) -> None:
    from app.store import atomic_write_bytes

    try:
        atomic_write_bytes(path, data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _read_demo(path: Path, topic: str | None = None) -> Any:
    from app.recordings import read_demo

    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    try:
        return read_demo(path, topic=topic)
    except ValueError as exc:
        raise UsageError(f"{path}: {exc}") from exc


def _load_skill(path: Path) -> Any:
    from rpdmp import Skill

    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a model JSON file ({exc})") from exc
    try:
        return Skill.from_dict(data)
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"{path}: not a usable model: {exc}") from exc


def _demo_bytes(demo: Any) -> bytes:
    from app.recordings import write_demo

    buf = io.BytesIO()
    write_demo(demo, buf)
    return buf.getvalue()


# ------------------------------------------------------------------------------- commands


def _recording_path(path: Path) -> Path:
    """A file, or the storage file of a ROS 2 bag folder (metadata.yaml beside a .db3/.mcap)."""
    if path.is_dir():
        files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3"))
        if not files:
            raise UsageError(f"{path}: a folder without a .mcap or .db3 file")
        return files[0]
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    return path


def _import_options(args: argparse.Namespace, path: Path) -> Any:
    from app.recordings import ImportOptions

    markers = tuple(m.strip() for m in (args.markers or "").split(",") if m.strip())
    if args.markers and len(markers) != 3:
        raise UsageError(f"--markers: name three markers of a rigid cluster, got {len(markers)}")
    return ImportOptions(
        format=args.format,
        topic=getattr(args, "topic", None),
        parent_frame=getattr(args, "parent_frame", None),
        child_frame=getattr(args, "child_frame", None),
        markers=markers,
        quaternion_order=getattr(args, "quaternion_order", "xyzw"),
        units=getattr(args, "units", "") or "",
        filename=path.name,
    )


def cmd_import(args: argparse.Namespace) -> int:
    """Read a recording of any format and write it in the studio layout."""
    from app.fitting import check_demo_usable
    from app.recordings import as_stored, read_demo

    path = _recording_path(args.file)
    opts = _import_options(args, path)
    try:
        demo = read_demo(path, opts)
        check_demo_usable(demo)
    except ValueError as exc:
        raise UsageError(f"{args.file}: {exc}") from exc
    demo = as_stored(demo, path.name)
    if args.name:
        demo.name = args.name
    _write_bytes(args.output, _demo_bytes(demo))
    print(
        f"{args.output}: {demo.n_samples} poses over {demo.duration_s:.3f} s from "
        f"{demo.metadata.get('source_format', '?')} "
        f"({demo.metadata.get('source_topic') or demo.metadata.get('tf_chain') or path.name})"
    )
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    """List what a recording holds: topics, schemas, counts, rates, /tf frames."""
    from app.recordings import inspect

    path = _recording_path(args.file)
    try:
        info = inspect(path, _import_options(args, path))
    except ValueError as exc:
        raise UsageError(f"{args.file}: {exc}") from exc
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{args.file}: {info['format']}")
    for t in info.get("topics", []):
        rate = f"{t['rate_hz']:.1f} Hz" if t.get("rate_hz") else "-"
        pose = "pose" if t["gives_pose"] else ""
        print(f"  {t['topic']:<30} {t['schema']:<36} {t['messages']:>8}  {rate:>10}  {pose}")
    for f in info.get("frames", []):
        kind = "static" if f["static"] else f"{f['transforms']} transforms"
        print(f"  tf {f['parent']} -> {f['frame']} ({kind})")
    if info.get("columns"):
        print(f"  columns: {', '.join(info['columns'])}")
    if info.get("markers"):
        print(f"  markers: {', '.join(info['markers'])}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from app.main import create_app
    from app.settings import Settings

    try:
        settings = Settings.from_env(
            host=args.host,
            port=args.port,
            data_dir=args.data,
            max_upload_mb=args.max_upload_mb,
            simulation=False if args.no_sim else None,
            viser_port=args.viser_port,
            viewer=False if args.no_viewer else None,
            # fits in worker processes unless RPDMP_WORK_PROCESSES says otherwise
            work_processes=None if "RPDMP_WORK_PROCESSES" in os.environ else True,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        probe = settings.data_dir / ".rpdmp-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UsageError(
            f"--data: cannot use {settings.data_dir} as the data folder: {exc.strerror or exc}"
        ) from exc
    auth = "token required" if settings.token else "no token"
    print(
        f"rpdmp studio on http://{settings.host}:{settings.port} (data in {settings.data_dir}, "
        f"{auth})",
        file=sys.stderr,
    )
    from app.api import connections

    connections.raise_descriptor_limit()
    connections.install_log_limits()
    app = create_app(settings)
    connections.freeze_startup_objects()
    # slow clients bounded: timeouts, a connection cap, accepting in small batches
    connections.serve(app, settings.host, settings.port, args.serve_log_level or args.log_level)
    return 0


def _fit_options(args: argparse.Namespace) -> dict[str, Any]:
    opts = {
        "n_basis": args.n_basis,
        "alpha_z": args.alpha_z,
        "beta_z": args.beta_z,
        "orientation": args.orientation,
        "regression": args.regression,
        "transport": True if args.transport else None,
        "period_s": args.period,
        "start_s": args.start,
        "end_s": args.end,
        "one_period": True if args.one_period else None,
    }
    return {k: v for k, v in opts.items() if v is not None}


def cmd_fit(args: argparse.Namespace) -> int:
    from app.fitting import FitError, fit_skill

    demo = _read_demo(args.demo, args.topic)
    try:
        result = fit_skill(demo, _fit_options(args))
    except FitError as exc:
        raise UsageError(f"{args.demo}: {exc}") from exc
    _write_bytes(args.output, json.dumps(result.skill.to_dict(), indent=1).encode())
    m = result.metrics
    span = m["span"]
    verified = "verified" if m["period_verified"] else "NOT verified by repetition"
    print(
        f"wrote {args.output}: period {m['period_s']:.4f} s, {m['n_cycles']} cycles used "
        f"(whole cycles from {span['start_s']:.3f} s to {span['end_s']:.3f} s; period "
        f"{verified})"
    )
    print(f"  {'channel':<12} {'shape':>22} {'timing':>22} {'spread':>22}")
    for name, shape in m["shape"].items():
        cells = [
            f"{e['mean']:.3g} / {e['max']:.3g} {e['unit']}" if e else "- (one period)"
            for e in (shape, m["timing"][name], m["spread"].get(name))
        ]
        print(f"  {name:<12} " + " ".join(f"{c:>22}" for c in cells))
    print(
        "  (mean / max; shape: against the model at each sample's phase, timing: the model "
        "run forward in time, spread: the recording's own cycle-to-cycle variation)"
    )
    for w in m["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    return 0


#: Most samples ``rpdmp rollout`` writes (about an hour at 500 Hz).
MAX_CLI_ROLLOUT_STEPS = 2_000_000


def cmd_rollout(args: argparse.Namespace) -> int:
    from app.fitting import max_stable_dt, rollout_demo

    skill = _load_skill(args.model)
    period = float(skill.period_)
    dt_max = max_stable_dt(skill)
    if args.dt > dt_max:
        raise UsageError(
            f"--dt: {args.dt:g} s is too coarse for this model (period {period:.3g} s): its "
            f"integration is stable up to {dt_max:.3g} s"
        )
    n_steps = round(args.periods * period / args.dt) + 1
    if n_steps > MAX_CLI_ROLLOUT_STEPS:
        # the command line says exactly what to write: refuse rather than choose
        plural = "" if args.periods == 1 else "s"
        raise UsageError(
            f"the rollout would be {n_steps:,} samples ({args.periods:g} period{plural} of "
            f"{period:.4g} s at {args.dt:g} s steps); at most {MAX_CLI_ROLLOUT_STEPS:,}: "
            "fewer --periods or a larger --dt"
        )
    demo = rollout_demo(skill, args.periods, args.dt, name=f"rollout of {args.model.stem}")
    _write_bytes(args.output, _demo_bytes(demo))
    print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from app.fitting import demo_period

    demo = _read_demo(args.demo, args.topic)
    found = demo_period(demo)
    period = found["period_s"]
    span = found["span"] or {}
    info = {
        "file": str(args.demo),
        "name": demo.name,
        "source": demo.source,
        "flavour": demo.metadata.get("flavour"),
        "topic": demo.metadata.get("topic"),
        "pose_topics": [s for s in demo.metadata.get("pose_topics", "").split(",") if s],
        "n_samples": demo.n_samples,
        "duration_s": demo.duration_s,
        "rate_hz": (demo.n_samples - 1) / demo.duration_s if demo.duration_s > 0 else None,
        "channels": demo.channels,
        "period_s": period,
        "period_verified": found["period_verified"],
        "n_cycles": found["n_cycles"],
        "span_start_s": span.get("start_s"),
        "span_end_s": span.get("end_s"),
        "robot": demo.robot,
        "scene": demo.scene,
    }
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    for key, value in info.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        elif isinstance(value, list):
            value = ", ".join(value)
        print(f"{key:<15} {value}")
    return 0


def cmd_teach(args: argparse.Namespace) -> int:
    if not args.scripted:
        raise UsageError(
            "interactive teaching runs in the browser (rpdmp serve); pass --scripted for the "
            "built-in teacher"
        )
    if args.handover_after is not None:
        return _teach_handover(args)
    from app.sim.tasks import RunHooks, teach_scripted

    progress = Progress(f"teach {args.scene}")
    unit = "turns" if args.scene == "drill" else "s simulated"

    def show(snap: dict[str, Any]) -> None:
        state = snap.get("scene_state") or {}
        if args.scene == "drill" and "wheel_turns" in state:
            progress(f"{state['wheel_turns']:.2f} of {args.periods} {unit}")
        else:
            progress(f"{float(snap.get('time', 0.0)):.1f} {unit}")

    hooks = RunHooks(publish=show, publish_every=100)
    try:
        demo = teach_scripted(args.scene, args.periods, seed=args.seed, hooks=hooks)
    except ValueError as exc:
        raise UsageError(_option_words(str(exc))) from exc
    progress.done(f"recorded {demo.n_samples} samples, {demo.duration_s:.1f} s")
    _write_bytes(args.output, _demo_bytes(demo))
    print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    return 0


def _teach_handover(args: argparse.Namespace) -> int:
    """The scripted person teaches N cycles, hands over, the robot does --periods more."""
    from app.sim.online import run_scripted_handover

    try:
        out = run_scripted_handover(
            args.scene,
            args.handover_after,
            args.periods,
            seed=args.seed,
            stiffness=args.handover_stiffness,
        )
    except RuntimeError as exc:
        sys.stderr.write(f"rpdmp teach: {exc}\n")
        return 1
    demo, report = out["demo"], out["report"]
    _write_bytes(args.output, _demo_bytes(demo))
    model_path = args.output.with_suffix(".online.json")
    _write_bytes(model_path, json.dumps(out["skill"].to_dict(), allow_nan=False).encode())
    print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    print(f"wrote {model_path}: the online skill")
    print(
        f"handed over after {report['taught_cycles']:.2f} cycles; the robot did "
        f"{report['robot_cycles']:.2f} in {report['robot_s']:.1f} s, within "
        f"{report['deviation_max_m'] * 1000:.1f} mm (mean {report['deviation_mean_m'] * 1000:.1f}"
        f" mm) of the last demonstrated cycle; learner: {report['learner']}"
    )
    saw = report.get("saw")
    if saw:
        print(
            f"saw ({report['stiffness']} stiffness): {saw['robot_strokes']:.0f} strokes of "
            f"{saw['robot_amplitude_m'] * 1000:.0f} mm in {saw['robot_period_s']:.2f} s (taught: "
            f"{saw['taught_amplitude_m'] * 1000:.0f} mm in {saw['taught_period_s']:.2f} s); "
            f"along the saw {saw['k_toward_partner']:.0f} N/m toward the partner, "
            f"{saw['k_toward_robot']:.0f} N/m back"
        )
    return 0


def report_lines(report: dict[str, Any]) -> list[str]:
    """The replay report as aligned ``label: value unit`` lines (the words the page shows)."""
    from app.sim.reports import report_text

    return report_text(report)


def cmd_replay(args: argparse.Namespace) -> int:
    from app.sim.reports import DONE_STATUSES
    from app.sim.tasks import RunHooks, replay_skill

    skill = _load_skill(args.model)
    progress = Progress(f"replay in {args.scene}")
    total = (args.periods or 3) * float(getattr(skill, "period_", 0.0) or 0.0)

    def show(snap: dict[str, Any]) -> None:
        progress(f"{float(snap.get('time', 0.0)):.1f} of {total:.1f} s simulated")

    try:
        demo, report = replay_skill(
            skill, args.scene, args.periods, hooks=RunHooks(publish=show, publish_every=100)
        )
    except ValueError as exc:
        raise UsageError(_option_words(str(exc))) from exc
    progress.done(f"{report.get('status')} after {report.get('duration_s') or 0.0:.1f} s")
    if demo.n_samples:
        _write_bytes(args.output, _demo_bytes(demo))
        print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    print("\n".join(report_lines(report)))
    status = report.get("status", "completed")
    if status not in DONE_STATUSES:
        kept = (
            f"; the {demo.n_samples} samples recorded are in {args.output}"
            if demo.n_samples
            else ""
        )
        print(
            f"rpdmp replay: the task was not done ({status}): {report.get('reason', '')}{kept}",
            file=sys.stderr,
        )
        return EXIT_TASK_FAILED
    return 0


# ------------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rpdmp", description="rpdmp studio: periodic skills from demos")
    parser.add_argument(
        "--log-level",
        default="warning",
        choices=["debug", "info", "warning", "error"],
        help="log messages of at least this level on stderr (default warning)",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, fn: Callable[[argparse.Namespace], int], help: str) -> Any:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(func=fn)
        return p

    p = command("serve", cmd_serve, "Run the studio (API, pages, simulation)")
    p.add_argument(
        "--host",
        help="bind address (default RPDMP_HOST or 127.0.0.1); any "
        "non-loopback address needs RPDMP_TOKEN",
    )
    p.add_argument("--port", type=int, help="API port (default RPDMP_PORT or 8000)")
    p.add_argument(
        "--data",
        type=Path,
        help="data folder (default RPDMP_DATA_DIR, else $XDG_DATA_HOME/rpdmp or "
        "~/.local/share/rpdmp)",
    )
    p.add_argument(
        "--max-upload-mb",
        type=_positive_float,
        help="upload size limit (default RPDMP_MAX_UPLOAD_MB or 256)",
    )
    p.add_argument(
        "--no-sim", action="store_true", help="do not start the simulation (default: start it)"
    )
    p.add_argument(
        "--viser-port",
        type=int,
        help="port of the 3D viewer's viser server (default RPDMP_VISER_PORT or 8080; 0 picks "
        "a free one)",
    )
    p.add_argument(
        "--no-viewer",
        action="store_true",
        help="do not start the 3D viewer (default RPDMP_VIEWER, else on with the simulation)",
    )
    p.add_argument(
        "--log-level",
        dest="serve_log_level",
        choices=["debug", "info", "warning", "error"],
        help="server log level (default: the global --log-level, warning)",
    )

    p = command("fit", cmd_fit, "Fit a skill to a demonstration; writes Skill.to_dict() JSON")
    p.add_argument("demo", type=Path, metavar="DEMO.mcap")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.json")
    p.add_argument("--topic", help="pose topic when the file holds several")
    p.add_argument("--n-basis", type=_positive_int, help="basis functions (default 30)")
    p.add_argument("--alpha-z", type=_positive_float, help="DMP gain alpha_z (default 48)")
    p.add_argument("--beta-z", type=_positive_float, help="DMP gain beta_z (default alpha_z/4)")
    p.add_argument("--orientation", choices=["quaternion", "so3"])
    p.add_argument("--regression", choices=["lstsq", "lwr", "rls"])
    p.add_argument("--transport", action="store_true", help="parallel transport of z")
    p.add_argument("--period", type=_positive_float, help="known period in s (else estimated)")
    p.add_argument(
        "--start", type=_non_negative_float, help="start of the span to use (s from the start)"
    )
    p.add_argument("--end", type=_positive_float, help="end of the span to use (s from the start)")
    p.add_argument(
        "--one-period",
        action="store_true",
        help="the span (the whole recording by default) is exactly one period",
    )

    p = command("rollout", cmd_rollout, "Roll a model out from phase 0 into an MCAP file")
    p.add_argument("model", type=Path, metavar="MODEL.json")
    p.add_argument("--periods", type=_positive_float, default=1.0)
    p.add_argument("--dt", type=_positive_float, default=0.002, help="time step in s")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.mcap")

    p = command("info", cmd_info, "Describe a demonstration file")
    p.add_argument("demo", type=Path, metavar="DEMO.mcap")
    p.add_argument("--topic", help="pose topic when the file holds several")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = command(
        "teach",
        cmd_teach,
        "Record a demonstration in the simulator (progress on stderr; interactive teaching "
        "by mouse runs in the browser: rpdmp serve)",
    )
    p.add_argument(
        "--scene",
        choices=SCENES,
        required=True,
        help="drill: turn the handwheel; saw: saw with the partner; free: wipe in free space",
    )
    p.add_argument(
        "--scripted", action="store_true", help="use the built-in scripted teacher (required)"
    )
    p.add_argument("--periods", type=_positive_int, default=5, help="cycles to teach (default 5)")
    p.add_argument(
        "--seed", type=_non_negative_int, default=0, help="random seed of the teacher (default 0)"
    )
    p.add_argument(
        "--handover-after",
        type=_positive_int,
        metavar="N",
        help="teach N cycles by dragging, hand over to the robot (the skill learned online), "
        "which does --periods more; the online skill is written next to DEMO (.online.json)",
    )
    p.add_argument(
        "--handover-stiffness",
        choices=["table", "learned", "taught"],
        default="table",
        help="the saw's hand-over stiffness: the table on the saw's live state (default), the "
        "online skill's stiffness channel, or the hand's 2000 N/m (docs/teaching.md)",
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="DEMO.mcap", help="file to write"
    )

    p = command(
        "replay",
        cmd_replay,
        "Execute a model in the simulator and record it (progress on stderr; exit code 1 when "
        "the run stopped or did not do the scene's task)",
    )
    p.add_argument("model", type=Path, metavar="MODEL.json", help="a model from rpdmp fit")
    p.add_argument(
        "--scene",
        choices=SCENES,
        required=True,
        help="the scene to run in: the one the model was taught in (free: the motion alone)",
    )
    p.add_argument("--periods", type=_positive_int, help="periods to run (default 3)")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="EXECUTED.mcap",
        help="file to write the executed run to",
    )

    def recording_options(p: Any) -> None:
        p.add_argument("file", type=Path, metavar="FILE", help=".mcap, .bag, .db3, .csv or .c3d")
        p.add_argument("--format", choices=["mcap", "bag", "db3", "csv", "c3d"])
        p.add_argument("--markers", help="C3D: three marker labels of a rigid cluster, a,b,c")

    p = command("import", cmd_import, "Convert a recording (bag, CSV, C3D, MCAP) to a demo")
    recording_options(p)
    p.add_argument("--topic", help="pose channel to use")
    p.add_argument("--parent-frame", help="/tf frame the pose is expressed in")
    p.add_argument("--child-frame", help="/tf frame whose pose is learned")
    p.add_argument("--quaternion-order", choices=["xyzw", "wxyz"], default="xyzw")
    p.add_argument("--units", help="CSV units: mm, or t=ms,x=mm,...")
    p.add_argument("--name", help="display name")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DEMO.mcap")
    p = command("inspect", cmd_inspect, "List a recording's topics, rates and /tf frames")
    recording_options(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # One BLAS thread per process (set before numpy loads): requests already run in parallel
    # threads, and BLAS threads on top of them oversubscribe the cores.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    if args.log_level != "debug":
        # numpy's overflow warnings on absurd options say nothing the one-line error does not
        warnings.simplefilter("ignore", RuntimeWarning)
    try:
        code: int = args.func(args)
    except UsageError as exc:
        sys.stderr.write(f"rpdmp {args.command}: error: {exc}\n")
        return EXIT_BAD_INPUT
    except (ValueError, OverflowError, MemoryError) as exc:
        # a value no check above caught: still one line, never a traceback
        logger.debug("rpdmp %s failed", args.command, exc_info=True)
        text = str(exc) or type(exc).__name__
        sys.stderr.write(f"rpdmp {args.command}: error: {_option_words(text)}\n")
        return EXIT_BAD_INPUT
    return code


_OPTION_NAMES = frozenset(
    {"periods", "period", "dt", "n_basis", "alpha_z", "beta_z", "start", "end", "seed", "scene"}
)


def _option_words(message: str) -> str:
    """A library message (``periods: ...``) with the argument named as the CLI option
    (``--periods: ...``)."""
    head, sep, rest = message.partition(":")
    if sep and head in _OPTION_NAMES:
        return f"--{head.replace('_', '-')}:{rest}"
    return message


if __name__ == "__main__":
    raise SystemExit(main())
