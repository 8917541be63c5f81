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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

logger = logging.getLogger("rpdmp.cli")

EXIT_BAD_INPUT = 2
SCENES = ("drill", "saw")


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


def _write_bytes(path: Path, data: bytes) -> None:
    from app.store import atomic_write_bytes

    try:
        atomic_write_bytes(path, data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _read_demo(path: Path, topic: str | None = None) -> Any:
    from app.mcap_io import read_demo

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
    from app.mcap_io import write_demo

    buf = io.BytesIO()
    write_demo(demo, buf)
    return buf.getvalue()


# ------------------------------------------------------------------------------- commands


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.main import create_app
    from app.settings import Settings

    try:
        settings = Settings.from_env(
            host=args.host,
            port=args.port,
            data_dir=args.data,
            max_upload_mb=args.max_upload_mb,
            simulation=False if args.no_sim else None,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    auth = "token required" if settings.token else "no token"
    print(
        f"rpdmp studio on http://{settings.host}:{settings.port} (data in {settings.data_dir}, "
        f"{auth})",
        file=sys.stderr,
    )
    uvicorn.run(
        create_app(settings), host=settings.host, port=settings.port, log_level=args.log_level
    )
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
            f"{e['mean']:.3g} / {e['max']:.3g} {e['unit']}"
            for e in (shape, m["timing"][name], m["spread"][name])
        ]
        print(f"  {name:<12} " + " ".join(f"{c:>22}" for c in cells))
    print(
        "  (mean / max; shape: against the model at each sample's phase, timing: the model "
        "run forward in time, spread: the recording's own cycle-to-cycle variation)"
    )
    for w in m["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def cmd_rollout(args: argparse.Namespace) -> int:
    from app.fitting import rollout_demo

    skill = _load_skill(args.model)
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
    from app.sim.tasks import teach_scripted

    demo = teach_scripted(args.scene, args.periods, seed=args.seed)
    _write_bytes(args.output, _demo_bytes(demo))
    print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from app.sim.tasks import replay_skill

    skill = _load_skill(args.model)
    try:
        demo, report = replay_skill(skill, args.scene, args.periods)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    if demo.n_samples:
        _write_bytes(args.output, _demo_bytes(demo))
        print(f"wrote {args.output}: {demo.n_samples} samples, {demo.duration_s:.3f} s")
    for key, value in report.items():
        print(f"  {key:<24} {value:.4g}" if isinstance(value, float) else f"  {key:<24} {value}")
    status = report.get("status", "completed")
    if status != "completed":
        kept = (
            f"; the {demo.n_samples} samples recorded are in {args.output}"
            if demo.n_samples
            else ""
        )
        print(
            f"rpdmp replay: the run stopped ({status}): {report.get('reason', '')}{kept}",
            file=sys.stderr,
        )
        return 1
    return 0


# ------------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rpdmp", description="rpdmp studio: periodic skills from demos")
    parser.add_argument(
        "--log-level", default="warning", choices=["debug", "info", "warning", "error"]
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
    p.add_argument("--data", type=Path, help="data folder (default RPDMP_DATA_DIR or recordings)")
    p.add_argument(
        "--max-upload-mb",
        type=_positive_float,
        help="upload size limit (default RPDMP_MAX_UPLOAD_MB or 256)",
    )
    p.add_argument("--no-sim", action="store_true", help="do not start the simulation")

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

    p = command("teach", cmd_teach, "Record a demonstration in the simulator")
    p.add_argument("--scene", choices=SCENES, required=True)
    p.add_argument("--scripted", action="store_true", help="use the built-in scripted teacher")
    p.add_argument("--periods", type=_positive_int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DEMO.mcap")

    p = command("replay", cmd_replay, "Execute a model in the simulator and record it")
    p.add_argument("model", type=Path, metavar="MODEL.json")
    p.add_argument("--scene", choices=SCENES, required=True)
    p.add_argument("--periods", type=_positive_int)
    p.add_argument("-o", "--output", type=Path, required=True, metavar="EXECUTED.mcap")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # One BLAS thread per process (set before numpy loads): requests already run in parallel
    # threads, and BLAS threads on top of them oversubscribe the cores.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    try:
        code: int = args.func(args)
    except UsageError as exc:
        sys.stderr.write(f"rpdmp {args.command}: error: {exc}\n")
        return EXIT_BAD_INPUT
    return code


if __name__ == "__main__":
    raise SystemExit(main())
