"""Real recordings: a hand's pose in recorded wheelchair propulsion, fitted by ``Skill.fit``.

The data (``$RPDMP_SHARED_DATA/wheelchair-propulsion/propulsion.npz``, Apache-2.0, see its
README) are motion capture of a person pushing a racing wheelchair on a trainer: about 18
strokes of about 0.54 s at 70 Hz, with short marker gaps. Each hand's pose is built from its
glove's three-marker cluster (position = mean of the markers, x along marker 1 -> 2, z normal
to the three) after short gaps are filled, and the pose is fitted by the public library only
(``Skill().fit(t, position=..., orientation=...)``, ``fit_report_``): the numbers here follow
the library's span and period finding as it is when ``make figures`` is run.

The reference the fit is held to is counted without the library: strokes are the peaks of the
hand's position along its main direction of motion, the median time between peaks is the
stroke duration.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from scipy.signal import find_peaks

from rpdmp import Skill

from .common import COMP, DPI, Array, Report, Row, save, shared_data_dir

#: gaps up to this many samples (about 0.1 s at 70 Hz, a fifth of a stroke) are interpolated
MAX_GAP = 7
DATA = Path("wheelchair-propulsion") / "propulsion.npz"
#: the targets: period within 2 % of the median stroke duration, strokes within one
PERIOD_TOLERANCE = 0.02
STROKE_TOLERANCE = 1.0
KINDS = ("shape", "timing", "spread")


def fill_gaps(x: Array, max_gap: int) -> tuple[Array, list[tuple[int, int]], list[tuple[int, int]]]:
    """Linear interpolation over runs of NaN frames of ``x`` (T, 3) up to ``max_gap`` samples.

    Returns the filled copy, the filled runs and the longer runs left as NaN, each as
    ``(first, length)``. Runs touching either end are not interpolated (nothing to join).
    """
    y = np.array(x, dtype=float)
    bad = ~np.all(np.isfinite(y), axis=1)
    filled: list[tuple[int, int]] = []
    left: list[tuple[int, int]] = []
    i, n = 0, len(y)
    while i < n:
        if not bad[i]:
            i += 1
            continue
        j = i
        while j < n and bad[j]:
            j += 1
        run = (i, j - i)
        if i == 0 or j == n or j - i > max_gap:
            left.append(run)
        else:
            w = (np.arange(i, j) - (i - 1)) / (j - (i - 1))
            y[i:j] = (1 - w)[:, None] * y[i - 1] + w[:, None] * y[j]
            filled.append(run)
        i = j
    return y, filled, left


def longest_good_run(ok: Array) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``ok``."""
    best, start = (0, 0), None
    for k, v in enumerate([*ok.tolist(), False]):
        if v and start is None:
            start = k
        elif not v and start is not None:
            if k - start > best[1] - best[0]:
                best = (start, k)
            start = None
    return best


def cluster_pose(m1: Array, m2: Array, m3: Array) -> tuple[Array, Array]:
    """Position (T, 3) and rotation matrices (T, 3, 3) of a three-marker rigid cluster."""
    pos = (m1 + m2 + m3) / 3.0
    x = m2 - m1
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    z = np.cross(m2 - m1, m3 - m1)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, x)
    return pos, np.stack([x, y, z], axis=-1)


def strokes_by_peaks(t: Array, pos: Array) -> dict[str, Any]:
    """Strokes counted without the library: peaks along the main direction of motion."""
    c = pos - pos.mean(axis=0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    s = c @ axis
    # a first guess of the stroke's length from the autocorrelation, for the peak spacing
    a = np.correlate(s, s, "full")[len(s) - 1 :]
    dips = np.flatnonzero(np.diff(np.sign(np.diff(a))) < 0) + 1
    lag = int(dips[np.argmax(a[dips])]) if dips.size else len(s) // 4
    peaks = None
    for sign in (1.0, -1.0):  # the sharper extreme of each stroke
        p, props = find_peaks(sign * s, distance=max(1, int(0.6 * lag)), prominence=0.3 * s.std())
        if peaks is None or props["prominences"].mean() > peaks[1]:
            peaks = (p, float(props["prominences"].mean()) if p.size else 0.0, sign)
    assert peaks is not None
    idx, _, sign = peaks
    durations = np.diff(t[idx])
    return {
        "axis_signal": s,
        "peaks": idx,
        "n_strokes": int(max(idx.size - 1, 0)),
        "median_s": float(np.median(durations)) if durations.size else math.nan,
        "wobble": float(durations.std() / durations.mean()) if durations.size > 1 else math.nan,
    }


def hand(points: Array, labels: list[str], side: str, rate: float) -> dict[str, Any]:
    """One hand's pose, its gaps, the reference strokes and the library's fit (or refusal)."""
    markers = []
    gaps = {"missing": 0, "filled": 0, "filled_runs": 0, "left_runs": 0}
    for k in (1, 2, 3):
        raw = points[:, labels.index(f"Glove{side}{k}")]
        gaps["missing"] += int((~np.all(np.isfinite(raw), axis=1)).sum())
        y, filled, left = fill_gaps(raw, MAX_GAP)
        gaps["filled"] += sum(n for _, n in filled)
        gaps["filled_runs"] += len(filled)
        gaps["left_runs"] += len(left)
        markers.append(y)
    ok = np.all(np.isfinite(np.concatenate(markers, axis=1)), axis=1)
    a, b = longest_good_run(ok)
    t_all = np.arange(len(ok)) / rate
    t = t_all[a:b]
    pos, rot = cluster_pose(*(m[a:b] for m in markers))
    ref = strokes_by_peaks(t, pos)
    res: dict[str, Any] = {
        "side": side,
        "t": t,
        "pos": pos,
        "gaps": gaps,
        "kept_samples": (a, b, len(ok)),
        "ref": ref,
    }
    try:
        skill = Skill().fit(t, position=pos, orientation=rot)
    except ValueError as exc:  # a refusal is a result: shown, and its row is off target
        res["refused"] = str(exc)
        return res
    rep = skill.fit_report_
    res["report"] = rep
    res["skill"] = skill
    return res


def error(rep: dict[str, Any], kind: str, channel: str) -> float:
    e = (rep.get("errors") or {}).get(kind, {}).get(channel)
    return math.nan if not e else float(e["mean"])


def cycles_panel(ax: Any, h: dict[str, Any], rep: dict[str, Any]) -> None:
    """The kept cycles, cut at the fitted period, along the main direction, and their mean."""
    t, s = h["t"], h["ref"]["axis_signal"] * 1000.0
    t0 = t[0] + rep["span"]["start_s"]
    per = rep["period_s"]
    u = np.linspace(0.0, per, 100, endpoint=False)
    cut = np.array([np.interp(t0 + k * per + u, t, s) for k in range(rep["span"]["n_cycles"])])
    for c in cut:
        ax.plot(u, c, color="0.6", linewidth=0.7)
    ax.plot(u, cut.mean(axis=0), color="k", linewidth=1.6, label="mean of the kept cycles")
    ax.set(xlabel="time in cycle (s)", ylabel="main direction (mm)")
    ax.set_title(
        f"{len(cut)} kept cycles cut every {per:.3f} s (the timing view: no phase alignment)",
        fontsize=8,
    )
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)


def fig_real(out: Path, report: Report, quick: bool) -> None:
    path = shared_data_dir() / DATA
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no wheelchair propulsion data (set RPDMP_SHARED_DATA to the data folder)"
        )
    d = np.load(path)
    points = np.asarray(d["points"], dtype=float)
    labels = [str(x) for x in d["labels"]]
    rate = float(d["rate_hz"])
    hands = [hand(points, labels, side, rate) for side in ("R", "L")]

    fig, axes = plt.subplots(
        2, 2, figsize=(14.0, 6.6), dpi=DPI, squeeze=False, gridspec_kw={"width_ratios": [3, 1]}
    )
    for ax, cyc_ax, h in zip(axes[:, 0], axes[:, 1], hands, strict=True):
        t, pos = h["t"], h["pos"]
        centred = (pos - pos.mean(axis=0)) * 1000.0
        for i, name in enumerate("xyz"):
            ax.plot(t, centred[:, i], color=COMP[i], linewidth=1.0, label=f"{name} (mm)")
        ref = h["ref"]
        for k, p in enumerate(ref["peaks"]):
            ax.axvline(t[p], color="0.5", linewidth=0.6, linestyle=":",
                       label="stroke (peak)" if k == 0 else None)  # fmt: skip
        rep = h.get("report")
        if rep is not None:
            s0 = t[0] + rep["span"]["start_s"]
            s1 = t[0] + rep["span"]["end_s"]
            ax.axvspan(s0, s1, color="tab:green", alpha=0.12, label="kept span (Skill.fit)")
            for k in range(rep["span"]["n_cycles"] + 1):
                ax.axvline(s0 + k * rep["period_s"], color="tab:green", linewidth=0.8)
            cycles_panel(cyc_ax, h, rep)
            title = (
                f"Glove{h['side']}: {rep['n_cycles']} cycles of {rep['period_s']:.3f} s kept "
                f"({rep['span']['start_s']:.2f}-{rep['span']['end_s']:.2f} s); by peaks "
                f"{ref['n_strokes']} strokes, median {ref['median_s']:.3f} s"
            )
        else:
            title = f"Glove{h['side']}: refused: {h['refused'][:110]}"
            cyc_ax.set_axis_off()
        ax.set_title(title, fontsize=9)
        ax.set(xlabel="time (s)", ylabel="hand position (mm, centred)")
        ax.legend(fontsize=7, ncol=5, loc="upper right")
        ax.set_ylim(top=ax.get_ylim()[1] + 0.35 * (ax.get_ylim()[1] - ax.get_ylim()[0]))
        ax.grid(alpha=0.3)
    fig.suptitle(
        "Recorded wheelchair propulsion: each hand's glove cluster, the span Skill.fit keeps "
        "(green, one line per cycle) and the strokes counted by peaks (dotted)",
        fontsize=9,
    )
    name = "real_wheelchair.png"
    save(fig, out, name, report, "Real recordings: wheelchair propulsion")

    lines = [
        "## Real recordings: wheelchair propulsion",
        "",
        "Motion capture of a person pushing a racing wheelchair on a trainer (public, "
        "Apache-2.0: kineticstoolkit's `kinematics_racing_propulsion.c3d`, "
        f"{points.shape[0]} frames at {rate:.2f} Hz): no one here made it, and it has what "
        "generated data lack: a tempo that wavers stroke to stroke, cycle-to-cycle shape "
        "change and marker gaps. Each hand's pose is its glove's three-marker cluster "
        "(position = mean of the markers, x along marker 1 -> 2, z normal to the three); gaps "
        f"of up to {MAX_GAP} samples are interpolated linearly, longer ones would cut the "
        "recording to its longest whole part. The pose is fitted by the public library alone, "
        "`Skill().fit(t, position=..., orientation=...)` with its defaults (span and period "
        "found by the library), and read from `fit_report_`. The reference is counted without "
        "the library: strokes are the peaks of the hand's position along its main direction of "
        "motion, the stroke duration the median time between peaks.",
        "",
        f"![Real recordings](figures/{name})",
        "",
        "| hand | marker frames missing / filled | strokes by peaks | median stroke (s) "
        "| tempo wobble | cycles kept | kept span (s) | period (s) | period vs median "
        "| verified | shape error (mm) | timing error (mm) | spread (mm) | shape / spread "
        "| timing / spread | orientation shape / timing / spread (rad) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for h in hands:
        ref, g, side = h["ref"], h["gaps"], h["side"]
        gap_text = f"{g['missing']} / {g['filled']}" + (
            f" ({g['left_runs']} longer runs cut)" if g["left_runs"] else ""
        )
        setting = (
            f"Glove{side}1..3 cluster pose, {len(h['t'])} samples at {rate:.0f} Hz, "
            "Skill() defaults"
        )
        ref_note = (
            f"reference: {ref['n_strokes']} strokes by peaks, median duration "
            f"{ref['median_s']:.3f} s"
        )
        rep = h.get("report")
        if rep is None:
            lines.append(
                f"| {side} | {gap_text} | {ref['n_strokes']} | {ref['median_s']:.3f} | "
                f"{100 * ref['wobble']:.1f} % | refused: {h['refused'].replace('|', '/')} "
                "| - | - | - | - | - | - | - | - | - | - |"
            )
            period_dev, strokes_off = math.inf, math.inf
            shape = timing = spread = math.nan
        else:
            period_dev = abs(rep["period_s"] / ref["median_s"] - 1.0)
            strokes_off = abs(rep["n_cycles"] - ref["n_strokes"])
            shape = 1000.0 * error(rep, "shape", "position")
            timing = 1000.0 * error(rep, "timing", "position")
            spread = 1000.0 * error(rep, "spread", "position")
            sp = rep["span"]
            lines.append(
                f"| {side} | {gap_text} | {ref['n_strokes']} | {ref['median_s']:.3f} | "
                f"{100 * ref['wobble']:.1f} % | {rep['n_cycles']} | "
                f"{sp['start_s']:.2f}-{sp['end_s']:.2f} | {rep['period_s']:.3f} | "
                f"{100 * (rep['period_s'] / ref['median_s'] - 1):+.1f} % | "
                f"{'yes' if rep['period_verified'] else 'no'} | {shape:.1f} | {timing:.1f} | "
                f"{spread:.1f} | {shape / spread:.2f} | {timing / spread:.2f} | "
                + " / ".join(f"{error(rep, k, 'orientation'):.3f}" for k in KINDS)
                + " |"
            )
            for w in rep.get("warnings") or []:
                ref_note += f"; warning: {w}"
        report.add(
            Row("real", f"Glove{side}: period vs median stroke duration", setting,
                "relative deviation", period_dev, None, None, PERIOD_TOLERANCE, ref_note),
            Row("real", f"Glove{side}: cycles kept vs strokes by peaks", setting,
                "strokes", float(strokes_off), None, None, STROKE_TOLERANCE,
                "the recording has no rest, approach or retreat: every stroke is periodic"),
        )  # fmt: skip
        if rep is not None:
            report.add(
                Row("real", f"Glove{side}: position shape error (mean)", setting, "mm", shape,
                    note="the learned cycle against each kept sample at the sample's phase"),
                Row("real", f"Glove{side}: position timing error (mean)", setting, "mm", timing,
                    note="the learned cycle played at the fitted period, against the recording"),
                Row("real", f"Glove{side}: position spread (mean)", setting, "mm", spread,
                    note="the recording's own cycle-to-cycle spread about its mean cycle"),
            )  # fmt: skip
    lines += [
        "",
        "Errors are the library's (`fit_report_['errors']`, position channel, mean distance "
        "in mm): **shape**, the learned cycle against each kept sample at that sample's phase; "
        "**timing**, the learned cycle played at the one fitted period against the recording "
        "(tempo wobble shows here); **spread**, the recording's own cycle-to-cycle spread about "
        "its mean cycle, the scale the other two are read against: a shape error near the "
        "spread means the learned cycle is as close to each stroke as the strokes are to each "
        "other; a timing error many times the spread means one fixed period drifts out of "
        "phase with the wavering tempo over the recording (the right panels: cycles cut at the "
        "fitted period, peaks wandering by the accumulated tempo changes). Targets (rows `real` "
        "of the table): the period within "
        f"{100 * PERIOD_TOLERANCE:.0f} % of the median stroke duration, the cycles kept within "
        f"{STROKE_TOLERANCE:.0f} of the strokes counted by peaks (the recording is periodic "
        "from end to end).",
        "",
    ]
    report.sections.append("\n".join(lines))
