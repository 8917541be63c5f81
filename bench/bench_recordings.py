"""Whole recordings as a person makes them: span finding, period, cycles, errors, fit time.

Run: ``.venv/bin/python bench/bench_recordings.py`` (about a minute on 2 cores; ``--quick`` for
12 recordings instead of 60; ``--real`` for tables 5, 5b and 6 only).

Recordings come from :func:`rpdmp.testing.realistic_recording` (the generator the tests use):
0.5 s rest at the robot's home pose, a 1.5 s approach, 3..20 cycles (period 1.6 s at a rate
wavering by 10 %), tremor and sensor noise together 5 % of the cycle's RMS size, a 1.5 s retreat
and rest; position, orientation, and stiffness in every other recording. Each is fitted with
``Skill()`` (no options) and compared with the truth it was generated from.

Tables:

1. span and cycles: the kept span's ends against the true periodic part (in cycles), whole
   cycles counted exactly, the period's relative error, against the targets;
2. shape error over the recording's own cycle-to-cycle spread (position, orientation,
   stiffness), and the timing error for scale;
3. single-period recordings (no rest, approach or retreat): declared ``one_period=True``, the
   shape error against ``PeriodicDMP`` fitted to that period; undeclared, what the fit says;
4. fit time of a 60 s, 500 Hz recording and ``PeriodicDMP.fit`` on 1000 SPD(3) samples
   (process CPU time, the best of several runs);
5. real-like recordings (:func:`rpdmp.testing.real_like_options`: 16-26 strokes whose tempo
   varies 6-7 % stroke to stroke and drifts, orientation drifting more than it swings, 67 mm
   of position drift, small first strokes, a 2 s pause after which the stroke axis has turned
   up to 24 degrees, a hold before the retreat, NaN and missing samples), passed through
   :func:`rpdmp.gaps.fill_gaps` and ``Skill.find_span``: the span's ends, the period, the
   strokes and the gaps against the truth; the period against the generator's mean stroke
   (the target) and, for scale, against the true mean cycle over the kept span alone (its
   time less the pause over the true phase's turns in it): the strokes' tempo varies 6-7 %,
   so a period measured on some strokes differs from the mean of all by about that over the
   square root of the strokes left out; 5b is the same on a second set of 60 recordings (seeds
   3000-3059), a check that the estimate holds beyond the first set;
6. the wheelchair-propulsion recording (real motion capture, each hand's pose from its marker
   cluster): the period against the median stroke duration measured by the peaks of the
   hand's forward coordinate, whole strokes, every gap, and the fit's errors.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import format_table, verdict

from rpdmp import PeriodError, PeriodicDMP, Skill
from rpdmp.gaps import fill_gaps
from rpdmp.manifolds import SPD, Euclidean
from rpdmp.testing import drilling_stiffness_cycle, real_like_options, realistic_recording
from tests import wheelchair

CHANNELS = ("position", "orientation", "stiffness")


def fit(rec: Any, **kwargs: Any) -> Skill:
    return Skill().fit(
        rec.t,
        position=rec.position,
        orientation=rec.orientation,
        stiffness=rec.stiffness,
        **kwargs,
    )


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def spans(n: int) -> tuple[str, str]:
    rows, ratios = [], []
    rng = np.random.default_rng(2026)
    ok_span = exact = 0
    per_err: list[float] = []
    timing: list[float] = []
    failures: list[str] = []
    for i in range(n):
        k = int(rng.integers(3, 21))
        rec = realistic_recording(k, seed=1000 + i, stiffness=i % 2 == 0)
        try:
            skill = fit(rec)
        except ValueError as exc:
            failures.append(f"recording {i} ({k} cycles): {exc}")
            continue
        rep = skill.fit_report_
        d0 = (rep["span"]["start_s"] - rec.start_s) / rec.period
        d1 = (rep["span"]["end_s"] - rec.end_s) / rec.period
        ok_span += abs(d0) <= 0.5 and abs(d1) <= 0.5
        exact += skill.n_cycles_ == k
        per_err.append(abs(skill.period_ / rec.period - 1.0))
        e = rep["errors"]
        ratios.append(
            [e["shape"][c]["mean"] / e["spread"][c]["mean"] for c in CHANNELS if c in e["shape"]]
        )
        timing.append(e["timing"]["position"]["mean"] / e["shape"]["position"]["mean"])
    pe = np.asarray(per_err) * 100.0
    rows = [
        [
            "kept span within 1/2 cycle at both ends",
            f"{ok_span} / {n}",
            f">= {round(58 * n / 60)} / {n}",
            "PASS" if ok_span >= round(58 * n / 60) else "FAIL",
        ],
        [
            "whole cycles counted exactly",
            f"{exact} / {n}",
            f"{n} / {n}",
            "PASS" if exact == n else "FAIL",
        ],
        ["period error, mean (%)", f"{pe.mean():.3f}", "<= 0.5", verdict(pe.mean(), 0.5)],
        ["period error, max (%)", f"{pe.max():.3f}", "<= 1", verdict(pe.max(), 1.0)],
    ]
    t1 = format_table(
        f"1. span and cycles ({n} recordings, 3-20 cycles, 10 % rate wobble, 5 % noise)",
        ["figure", "value", "target", ""],
        rows,
    )
    if failures:
        t1 += "refused:\n" + "\n".join(f"  {f}" for f in failures) + "\n"
    by_channel: dict[str, list[float]] = {c: [] for c in CHANNELS}
    for rec_ratios, _ in zip(ratios, range(len(ratios)), strict=True):
        for c, r in zip(CHANNELS, rec_ratios, strict=False):
            by_channel[c].append(r)
    rows2 = []
    for c, vals in by_channel.items():
        if not vals:
            continue
        v = np.asarray(vals)
        rows2.append(
            [c, f"{v.mean():.3f}", f"{v.max():.3f}", "<= 1.5", verdict(float(v.max()), 1.5)]
        )
    tm = np.asarray(timing)
    rows2.append(["timing / shape (position)", f"{tm.mean():.2f}", f"{tm.max():.2f}", "-", "-"])
    t2 = format_table(
        "2. shape error over the recording's own cycle-to-cycle spread (mean errors)",
        ["channel", "mean ratio", "max ratio", "target", ""],
        rows2,
    )
    return t1, t2


def single_periods(n: int) -> str:
    rows = []
    invented = 0
    worst = 0.0
    for i in range(n):
        rec = realistic_recording(
            1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0, seed=500 + i
        )
        dt = float(rec.t[1] - rec.t[0])
        declared = Skill(n_basis=30).fit(rec.t, position=rec.position, one_period=True)
        dmp = PeriodicDMP(Euclidean(3), n_basis=30).fit(rec.position, dt)
        err_dmp = float(np.linalg.norm(dmp.rollout(rec.t.size) - rec.position, axis=1).mean())
        err_skill = declared.fit_report_["errors"]["shape"]["position"]["mean"]
        worst = max(worst, err_skill / err_dmp)
        try:
            undeclared = Skill().fit(rec.t, position=rec.position, orientation=rec.orientation)
            rep = undeclared.fit_report_
            outcome = "fitted, flagged" if not rep["period_verified"] else "fitted, VERIFIED"
            invented += bool(rep["period_verified"]) or not rep["warnings"]
        except PeriodError as exc:
            outcome = "refused: " + str(exc)[:60] + "..."
        if i < 5:
            rows.append([str(i), f"{err_skill * 1e3:.3f}", f"{err_dmp * 1e3:.3f}", outcome])
    table = format_table(
        f"3. single-period recordings ({n}; first 5 shown): declared one_period vs "
        "PeriodicDMP (mean position error, mm), and undeclared",
        ["#", "Skill one_period", "PeriodicDMP", "undeclared"],
        rows,
    )
    table += (
        f"worst Skill / PeriodicDMP error ratio: {worst:.3f}; undeclared fits reported with an "
        f"unflagged period: {invented} of {n} (target 0) {'PASS' if invented == 0 else 'FAIL'}\n"
    )
    return table


def speed(repeats: int) -> str:
    rec = realistic_recording(33, seed=7, sample_rate=500.0, stiffness=True)
    dur = float(rec.t[-1] - rec.t[0])
    k = drilling_stiffness_cycle(1000)
    rows = []
    for label, chans in (
        ("position + orientation", {"position": rec.position, "orientation": rec.orientation}),
        (
            "position + orientation + stiffness",
            {"position": rec.position, "orientation": rec.orientation, "stiffness": rec.stiffness},
        ),
    ):
        t = best_time(lambda chans=chans: Skill().fit(rec.t, **chans), repeats)
        target = 0.150 if "stiffness" not in label else None
        rows.append(
            [f"Skill.fit, {dur:.0f} s at 500 Hz, {label}", f"{t * 1e3:.0f}", "<= 150" if target
             else "-", verdict(t, target)]
        )  # fmt: skip
    dmp = PeriodicDMP(SPD(3))
    t = best_time(lambda: dmp.fit(k, 0.002), 3 * repeats)
    rows.append(
        ["PeriodicDMP.fit, 1000 SPD(3) samples", f"{t * 1e3:.1f}", "<= 8", verdict(t, 8e-3)]
    )
    return format_table(
        "4. fit time (ms, process CPU time, best of runs)", ["fit", "ms", "target", ""], rows
    )


def real_like(n: int, first_seed: int = 2000, label: str = "5") -> str:
    ends = strokes_ok = strokes_exact = gaps_ok = refused = 0
    per_err: list[float] = []
    kept_err: list[float] = []
    d_start: list[float] = []
    d_end: list[float] = []
    for i in range(n):
        rec = realistic_recording(**real_like_options(first_seed + i))
        g = fill_gaps(rec.t, {"position": rec.position, "orientation": rec.orientation})
        n_nan = sum(x.kind == "nan" for x in g.gaps)
        n_missing = sum(x.n_samples for x in g.gaps if x.kind == "missing")
        gaps_ok += n_nan == len(rec.nan_gaps) and n_missing == rec.missing_times.size
        try:
            span = Skill().find_span(g.t, **g.channels)
        except PeriodError:
            refused += 1
            continue
        t = g.t - rec.t[0]
        d0 = (t[span.start] - rec.start_s) / rec.period
        d1 = (t[min(span.stop, t.size - 1)] - rec.end_s) / rec.period
        d_start.append(d0)
        d_end.append(d1)
        ends += abs(d0) <= 1.0 and abs(d1) <= 1.0
        strokes_ok += abs(span.n_strokes - rec.n_cycles) <= 1
        strokes_exact += span.n_strokes == rec.n_cycles
        per_err.append(abs(span.period / rec.period - 1.0) * 100.0)
        # the true mean cycle over the kept span alone: its time less the pause over the
        # cycles the true phase ran through in it
        tr, ok = rec.t - rec.t[0], np.isfinite(rec.phase)
        t0, t1 = t[span.start], t[min(span.stop, t.size - 1)]
        turns = float(np.diff(np.interp([t0, t1], tr[ok], rec.phase[ok]))[0]) / (2.0 * np.pi)
        a0, a1 = max(t0, rec.start_s), min(t1, rec.end_s)
        held = 0.0 if rec.pause is None else max(0.0, min(a1, rec.pause[1]) - max(a0, rec.pause[0]))
        kept_err.append(abs(span.period * turns / (a1 - a0 - held) - 1.0) * 100.0)
    pe = np.asarray(per_err) if per_err else np.asarray([np.inf])
    ke = np.asarray(kept_err) if kept_err else np.asarray([np.inf])
    need = round(58 * n / 60)
    rows = [
        ["span within one cycle at both ends", f"{ends} / {n}", f">= {need} / {n}",
         "PASS" if ends >= need else "FAIL"],
        ["  start, end off by (cycles, mean |.|)",
         f"{np.mean(np.abs(d_start)):.2f}, {np.mean(np.abs(d_end)):.2f}", "-", "-"],
        ["period error, mean (%)", f"{pe.mean():.3f}", "-", "-"],
        ["period error, max (%)", f"{pe.max():.3f}", "<= 1", verdict(float(pe.max()), 1.0)],
        ["recordings with period error <= 1 %", f"{int(np.sum(pe <= 1.0))} / {n}", "-", "-"],
        ["  against the kept span's own mean cycle: mean, max (%)",
         f"{ke.mean():.3f}, {ke.max():.3f}", "-", "-"],
        ["strokes counted within one", f"{strokes_ok} / {n}", f"{n} / {n}",
         "PASS" if strokes_ok == n else "FAIL"],
        ["  counted exactly", f"{strokes_exact} / {n}", "-", "-"],
        ["every gap reported", f"{gaps_ok} / {n}", f"{n} / {n}",
         "PASS" if gaps_ok == n else "FAIL"],
        ["refused", f"{refused} / {n}", "0", "PASS" if refused == 0 else "FAIL"],
    ]  # fmt: skip
    return format_table(
        f"{label}. real-like recordings ({n}, seeds {first_seed}-{first_seed + n - 1}: 16-26 "
        "strokes, tempo jitter and drift, orientation and position drift, small first strokes, "
        "a pause with a turned axis, a hold, gaps)",
        ["figure", "value", "target", ""],
        rows,
    )


def wheelchair_table() -> str:
    rows = []
    for side in ("R", "L"):
        h = wheelchair.hand(side)
        g = fill_gaps(h.t, {"position": h.position, "orientation": h.orientation})
        span = Skill().find_span(g.t, **g.channels)
        peaks = wheelchair.strokes(g.t, g.channels["position"])
        median = float(np.median(np.diff(peaks)))
        err = abs(span.period / median - 1.0) * 100.0
        rep = Skill().fit(g.t, **g.channels).fit_report_
        e = rep["errors"]
        t = g.t - g.t[0]
        rows.append(
            [
                side,
                f"{span.period:.4f}",
                f"{median:.4f}",
                f"{err:.2f} {verdict(err, 2.0)}",
                f"{span.n_strokes} / {peaks.size - 1}",
                f"{len(g.gaps)} / {len(h.missing_runs)}",
                f"{t[span.start]:.2f}-{t[min(span.stop, t.size - 1)]:.2f}",
                " ".join(
                    f"{e[k]['position']['mean'] * 1e3:.0f}" for k in ("shape", "timing", "spread")
                ),
                str(rep["period_verified"]),
            ]
        )
    return format_table(
        "6. wheelchair propulsion (each hand; strokes peak to peak; target: period within 2 % "
        "of the median stroke, strokes within one, every gap reported)",
        ["hand", "period s", "median stroke s", "err %", "strokes / peaks",
         "gaps / missing runs", "span s", "shape timing spread (mm)", "verified"],
        rows,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="12 recordings instead of 60")
    parser.add_argument("--real", action="store_true", help="only tables 5, 5b and 6")
    args = parser.parse_args()
    n = 12 if args.quick else 60
    if args.real:
        print(real_like(n))
        print(real_like(n, 3000, "5b"))
        print(wheelchair_table())
        return
    t1, t2 = spans(n)
    print(t1)
    print(t2)
    print(single_periods(6 if args.quick else 20))
    print(speed(2 if args.quick else 5))
    print(real_like(n))
    print(real_like(n, 3000, "5b"))
    print(wheelchair_table())


if __name__ == "__main__":
    main()
