"""Figure 4: the public R-LASA orientation shapes, mirrored into cycles."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpdmp.baselines import NormalizedQuaternionDMP
from rpdmp.manifolds import UnitQuaternion

from .common import (
    COMP,
    DEMO_STYLE,
    PAPER,
    PAPER_TEXT,
    PLOT_POINTS,
    REPRO_STYLE,
    Report,
    default_dmp,
    load_uq,
    new_figure,
    paper_dmp,
    paper_row,
    quat_dist,
    rlasa_shapes,
    rollout_cycles,
    save,
    shared_data_dir,
)


def fig4(out: Path, report: Report, quick: bool) -> None:
    shapes = rlasa_shapes("uq")
    if not shapes:
        raise FileNotFoundError(
            f"{shared_data_dir()}: no R-LASA orientation data (set RPDMP_SHARED_DATA to the "
            "folder holding r-lasa/ and letter-c/)"
        )
    stride = 8 if quick else 2  # every 2nd sample: 1000 per mirrored cycle
    shown = "GShape" if "GShape" in shapes else shapes[0]
    q, dt = load_uq(shown, stride)
    n = len(q)
    cycles = 3 if quick else 10
    s3 = UnitQuaternion()
    m_paper = paper_dmp(s3).fit(q, dt)
    m_def = default_dmp(s3).fit(q, dt)
    base = NormalizedQuaternionDMP(**PAPER).fit(q, dt)  # type: ignore[arg-type]
    r_paper = rollout_cycles(m_paper, n, cycles)
    e_paper = quat_dist(r_paper.reshape(cycles, n, 4), q[None]).mean(axis=1)
    e_def = quat_dist(rollout_cycles(m_def, n, cycles).reshape(cycles, n, 4), q[None]).mean(1)
    e_base = quat_dist(rollout_cycles(base, n, cycles).reshape(cycles, n, 4), q[None]).mean(1)

    fig, ax = new_figure(1, 2, 12.0, 3.6)
    tt = np.arange(n * cycles) * dt
    qd = np.tile(q, (cycles, 1))
    for i, name in enumerate("wxyz"):
        sp = max(1, len(tt) // PLOT_POINTS)
        ax[0, 0].plot(tt[::sp], qd[::sp, i], color=COMP[i], **DEMO_STYLE, label=f"q_{name}")
        ax[0, 0].plot(tt[::sp], r_paper[::sp, i], color=COMP[i], **REPRO_STYLE)
    for c in range(1, cycles):
        ax[0, 0].axvline(c * n * dt, color="0.7", linewidth=0.5)
    ax[0, 0].set(
        title=f"R-LASA '{shown}' + its mirror, {cycles} cycles (Quat-pDMP)",
        xlabel="time (s)", ylabel="component",
    )  # fmt: skip
    ax[0, 0].legend(fontsize=7, ncol=4, loc="lower right")
    k = np.arange(1, cycles + 1)
    wdt = 0.27
    ax[0, 1].bar(k - wdt, e_paper, wdt, label="Quat-pDMP (paper setting)")
    ax[0, 1].bar(k, e_def, wdt, label="Quat-pDMP (library defaults)")
    ax[0, 1].bar(k + wdt, e_base, wdt, label="classical pDMP + normalisation")
    ax[0, 1].set_yscale("log")
    ax[0, 1].set(title="mean error per cycle", xlabel="cycle", ylabel="arccos|q·q_demo| (rad)")
    ax[0, 1].set_xticks(k)
    lo = min(e_paper.min(), e_def.min(), e_base.min())
    hi = max(e_paper.max(), e_def.max(), e_base.max())
    ax[0, 1].set_ylim(lo / 2, hi * 8)  # room for the legend above the bars
    ax[0, 1].legend(fontsize=7, loc="upper center", ncol=2)
    ax[0, 1].grid(alpha=0.3, axis="y", which="both")
    save(fig, out, "fig4_mirror_cycles.png", report, "Fig. 4: mirrored trajectory, many cycles")

    # every shape: cycle 1 and cycle 2 (the plotted shape runs all cycles above)
    use = shapes[:2] if quick else shapes
    per: dict[str, list[float]] = {
        "paper": [], "defaults": [], "paper2": [], "defaults2": [], "base": []
    }  # fmt: skip
    for shape in use:
        qs, dts = load_uq(shape, stride)
        ns = len(qs)
        mp = paper_dmp(s3).fit(qs, dts)
        e = quat_dist(rollout_cycles(mp, ns, 2).reshape(2, ns, 4), qs[None]).mean(axis=1)
        per["paper"].append(float(e[0]))
        per["paper2"].append(float(e[1] / e[0]))
        md = default_dmp(s3).fit(qs, dts)
        e = quat_dist(rollout_cycles(md, ns, 2).reshape(2, ns, 4), qs[None]).mean(axis=1)
        per["defaults"].append(float(e[0]))
        per["defaults2"].append(float(e[1] / e[0]))
        bs = NormalizedQuaternionDMP(**PAPER).fit(qs, dts)  # type: ignore[arg-type]
        per["base"].append(float(quat_dist(bs.rollout(ns), qs).mean()))
    setting = f"R-LASA '{shown}' demo 0 + mirror ({n} samples/cycle), {PAPER_TEXT}"
    all_set = f"{len(use)} R-LASA shapes, demo 0 + mirror ({n} samples/cycle), {PAPER_TEXT}"
    metric = "S^3 distance (rad)"
    report.add(
        paper_row("4", f"Quat-pDMP mean error, cycle {cycles} / cycle 1", setting, "ratio",
            float(e_paper[-1] / e_paper[0]), None, float(e_def[-1] / e_def[0]), 1.05,
            "the paper: error does not grow over 10 cycles"),
        paper_row("4", f"Quat-pDMP mean error over cycle {cycles}", setting, metric,
            float(e_paper[-1]), None, float(e_def[-1]), 0.008,
            "held to the paper's Quat-pDMP figure 0.008"),
        paper_row("4", "classical pDMP + normalisation mean error, cycle 1", setting, metric,
            float(e_base[0]), None, None, None, "baseline on the same data"),
        paper_row("4", "Quat-pDMP mean error, cycle 1, mean over shapes", all_set, metric,
            float(np.mean(per["paper"])), None, float(np.mean(per["defaults"])), 0.008,
            "public data; held to the paper's Quat-pDMP figure 0.008"),
        paper_row("4", "Quat-pDMP mean error, cycle 1, worst shape", all_set, metric,
            float(np.max(per["paper"])), None, float(np.max(per["defaults"])), 0.008, ""),
        paper_row("4", "Quat-pDMP cycle 2 / cycle 1, worst shape", all_set, "ratio",
            float(np.max(per["paper2"])), None, float(np.max(per["defaults2"])), 1.05,
            "no growth over cycles"),
        paper_row("4", "classical pDMP + normalisation, mean over shapes", all_set, metric,
            float(np.mean(per["base"])), None, None, None, "baseline on the same data"),
    )  # fmt: skip
    report.sections.append(
        "## Fig. 4: a discrete motion made periodic, over many cycles\n\n"
        "The paper makes a discrete orientation motion periodic by appending its mirror "
        "(the motion followed by its reverse) and runs it for 10 cycles. Ours: the public "
        f"Riemannian LASA shape '{shown}' (demonstration 0, one sample in {stride}, {n} "
        f"samples per cycle after mirroring), {cycles} cycles, {PAPER_TEXT}; and all "
        f"{len(use)} shapes for cycle 1 and 2 in the table.\n\n"
        "![Fig. 4](figures/fig4_mirror_cycles.png)\n"
    )


# ============================================================================ Fig. 5
