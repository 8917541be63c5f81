"""Figure 6: SPD stiffness profiles."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from rpdmp.baselines import CholeskySPDDMP
from rpdmp.manifolds import SPD

from .common import (
    DEMO_STYLE,
    DPI,
    PAPER,
    PAPER_TEXT,
    REASON_TEXT,
    REPRO_STYLE,
    TWO_PI,
    Array,
    Report,
    Row,
    default_dmp,
    err_stats,
    letter_b,
    load_letter_c,
    load_spd,
    lstsq_wide_dmp,
    paper_dmp,
    paper_row,
    rlasa_shapes,
    rollout_cycles,
    save,
    spd_along_tangent,
    spd_dist,
    spd_profile,
)


def ellipse(ax: Any, center: Array, s: Array, scale: float, **kw: Any) -> None:
    """Draw the 2 x 2 SPD ``s`` as an ellipse (axes sqrt of eigenvalues times ``scale``)."""
    lam, vec = np.linalg.eigh(s)
    ang = math.degrees(math.atan2(vec[1, 1], vec[0, 1]))
    ax.add_patch(
        Ellipse(
            (float(center[0]), float(center[1])),
            2 * scale * math.sqrt(max(lam[1], 0.0)),
            2 * scale * math.sqrt(max(lam[0], 0.0)),
            angle=ang,
            fill=False,
            **kw,
        )
    )


def fig6(out: Path, report: Report, quick: bool) -> None:
    n = 500 if quick else 1000
    path = letter_b(n)
    s = spd_profile(n)
    dt = 10.0 / n  # 10 s per period
    spd2 = SPD(2)
    cycles = 1 if quick else 3
    models: dict[str, Any] = {
        "SPD-pDMP": paper_dmp(spd2).fit(s, dt),
        "SPD-pDMP + transport": paper_dmp(spd2, True).fit(s, dt),
        "Cholesky pDMP": CholeskySPDDMP(2, **PAPER).fit(s, dt),  # type: ignore[arg-type]
        "SPD-pDMP defaults": default_dmp(spd2).fit(s, dt),
        "SPD-pDMP defaults + transport": default_dmp(spd2, True).fit(s, dt),
        "SPD-pDMP lstsq wide": lstsq_wide_dmp(spd2).fit(s, dt),
        "Cholesky defaults": CholeskySPDDMP(2).fit(s, dt),
    }
    roll = {k: rollout_cycles(m, n, cycles) for k, m in models.items()}
    errs = {k: spd_dist(r, np.tile(s, (cycles, 1, 1))) for k, r in roll.items()}

    fig = plt.figure(figsize=(13.0, 4.4), dpi=DPI)
    ax = fig.add_subplot(1, 3, 1)
    ax.plot(*path.T, color="0.5", linewidth=0.8)
    rep = roll["SPD-pDMP"]
    for i in range(0, n, n // 24):
        ellipse(ax, path[i], s[i], 0.35, color="tab:blue", **DEMO_STYLE)
        ellipse(ax, path[i], rep[i], 0.35, color="tab:red", **REPRO_STYLE)
        ellipse(ax, path[i], roll["SPD-pDMP defaults"][i], 0.35, color="tab:green",
                linestyle=":", linewidth=1.4)  # fmt: skip
    ax.set_aspect("equal")
    ax.set(title="letter-B-like path: SPD along it", xlabel="x (cm)", ylabel="y (cm)")
    ax.legend(
        handles=[
            plt.Line2D([], [], color="tab:blue", **DEMO_STYLE, label="demonstration"),
            plt.Line2D([], [], color="tab:red", **REPRO_STYLE, label="SPD-pDMP (paper)"),
            plt.Line2D([], [], color="tab:green", linestyle=":", label="SPD-pDMP (defaults)"),
        ],
        fontsize=7,
        loc="upper right",
    )
    ax3 = fig.add_subplot(1, 3, 2, projection="3d")
    # the cone of 2 x 2 SPD matrices [[a, b], [b, c]]: a, c > 0, b^2 < a c
    top = float(np.max(s[:, [0, 1], [0, 1]])) * 1.1
    rr, th = np.meshgrid(np.linspace(0, top, 8), np.linspace(0, TWO_PI, 25))
    # boundary b^2 = a c in coordinates (a, c, sqrt(2) b): a = r(1+cos), c = r(1-cos)
    a_c = rr * (1 + np.cos(th)) / 2
    c_c = rr * (1 - np.cos(th)) / 2
    b_c = np.sqrt(2) * rr * np.sin(th) / 2
    ax3.plot_wireframe(a_c, c_c, b_c, color="0.8", linewidth=0.4)
    ax3.plot(s[:, 0, 0], s[:, 1, 1], np.sqrt(2) * s[:, 0, 1], color="tab:blue", **DEMO_STYLE)
    ax3.plot(rep[:, 0, 0], rep[:, 1, 1], np.sqrt(2) * rep[:, 0, 1], color="tab:red",
             **REPRO_STYLE, label="SPD-pDMP (paper setting)")  # fmt: skip
    rd = roll["SPD-pDMP defaults"]
    ax3.plot(rd[:, 0, 0], rd[:, 1, 1], np.sqrt(2) * rd[:, 0, 1], color="tab:green",
             linestyle=":", linewidth=1.4, label="SPD-pDMP (defaults)")  # fmt: skip
    ax3.plot([], [], color="tab:blue", **DEMO_STYLE, label="demonstration")
    ax3.legend(fontsize=7, loc="upper left")
    ax3.set(xlabel="S11", ylabel="S22", zlabel="√2 S12", title="the profile in the SPD cone")
    ax = fig.add_subplot(1, 3, 3)
    tt = np.arange(n * cycles) * dt
    for k, kd, colour in (
        ("SPD-pDMP", "SPD-pDMP defaults", "tab:red"),
        ("SPD-pDMP + transport", "SPD-pDMP defaults + transport", "tab:orange"),
        ("Cholesky pDMP", "Cholesky defaults", "tab:green"),
    ):
        ax.semilogy(tt, np.maximum(errs[k], 1e-7), color=colour, linewidth=1.0, label=k)
        ax.semilogy(tt, np.maximum(errs[kd], 1e-7), color=colour, linewidth=1.2, linestyle=":")
    ax.set_ylim(1e-5, 30.0)
    ax.set(xlabel="time (s)", ylabel="affine-invariant distance")
    ax.set_title(f"error over {cycles} period(s): paper setting solid, defaults dotted", fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper center")
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(
        f"SPD-pDMP (alpha_z = 48, beta_z = 12, N = 20), {n} samples per period; paper setting "
        "LWR (h = 2.5 N), defaults least squares (h = N)",
        fontsize=9,
    )
    save(fig, out, "fig6_spd_pdmp.png", report, "Fig. 6: SPD-pDMP along a letter-B-like path")

    setting = f"letter-B-like SPD(2) profile, {n} samples, {cycles} periods, {PAPER_TEXT}"
    metric = "affine-invariant distance"
    rows = [
        ("SPD-pDMP", "SPD-pDMP defaults", 0.008, 0.03),
        ("SPD-pDMP + transport", "SPD-pDMP defaults + transport", 0.006, 0.018),
    ]
    for k, kd, pm, px in rows:
        m1, x1 = err_stats(errs[k])
        m2, x2 = err_stats(errs[kd])
        report.add(
            paper_row(
                "6", f"{k} mean error over {cycles} periods", setting, metric, m1, pm, m2, pm
            ),
            paper_row("6", f"{k} max error over {cycles} periods", setting, metric, x1, px, x2, px),
        )
    report.add(
        Row("6", "SPD-pDMP mean error, LWR replaced by least squares", setting, metric,
            float(errs["SPD-pDMP lstsq wide"].mean()), None, None, None, REASON_TEXT),
    )  # fmt: skip
    st = spd_along_tangent(path)
    e_tan = spd_dist(paper_dmp(spd2).fit(st, dt).rollout(n), st)
    e_tand = spd_dist(default_dmp(spd2).fit(st, dt).rollout(n), st)
    cm, cx = err_stats(errs["Cholesky pDMP"])
    report.add(
        Row("6", "variant: long axis exactly along the B's tangent, mean, one period", setting,
            metric, float(e_tan.mean()), None, float(e_tand.mean()), None,
            "the corners turn the ellipse within a few samples: content beyond N = 20 "
            "(measured, no target)"),
        paper_row("6", f"Cholesky pDMP mean error over {cycles} periods", setting, metric, cm,
            None,
            float(errs["Cholesky defaults"].mean()), None, "baseline on the same data"),
        paper_row("6", f"Cholesky pDMP max error over {cycles} periods", setting, metric, cx,
            None,
            float(errs["Cholesky defaults"].max()), None, "baseline on the same data"),
    )  # fmt: skip

    # public data: every R-LASA SPD shape (mirrored) and the letter C
    shapes = rlasa_shapes("spd")
    use = shapes[:2] if quick else shapes
    stride = 8 if quick else 2  # every 2nd sample: 1000 per mirrored cycle
    res: dict[str, list[float]] = {"p": [], "pt": [], "d": [], "dt": [], "c": []}
    for shape in use:
        ss, dts = load_spd(shape, stride)
        ns = len(ss)
        res["p"].append(float(spd_dist(paper_dmp(spd2).fit(ss, dts).rollout(ns), ss).mean()))
        res["pt"].append(float(spd_dist(paper_dmp(spd2, True).fit(ss, dts).rollout(ns), ss).mean()))
        res["d"].append(float(spd_dist(default_dmp(spd2).fit(ss, dts).rollout(ns), ss).mean()))
        res["dt"].append(
            float(spd_dist(default_dmp(spd2, True).fit(ss, dts).rollout(ns), ss).mean())
        )
        cb = CholeskySPDDMP(2, **PAPER).fit(ss, dts)  # type: ignore[arg-type]
        res["c"].append(float(spd_dist(cb.rollout(ns), ss).mean()))
    lc, dtc = load_letter_c()
    nc = len(lc)
    e_lc = spd_dist(rollout_cycles(paper_dmp(spd2).fit(lc, dtc), nc, cycles),
                    np.tile(lc, (cycles, 1, 1)))  # fmt: skip
    e_lcd = spd_dist(rollout_cycles(default_dmp(spd2).fit(lc, dtc), nc, cycles),
                     np.tile(lc, (cycles, 1, 1)))  # fmt: skip
    e_lcc = spd_dist(
        rollout_cycles(CholeskySPDDMP(2, **PAPER).fit(lc, dtc), nc, cycles),  # type: ignore[arg-type]
        np.tile(lc, (cycles, 1, 1)),
    )
    # mirroring leaves two cusps (the profile's rate reverses at both ends of the letter)
    half = np.arange(nc)
    w = max(2, nc // 20)
    near = np.zeros(nc, dtype=bool)
    for c0 in (0, nc // 2):
        near |= np.abs((half - c0 + nc // 2) % nc - nc // 2) <= w
    e_c = e_lcd.reshape(cycles, nc)
    cusp = (
        f"not the paper's kind: mirroring the 100-step profile leaves two cusps; defaults "
        f"error {e_c[:, ~near].mean():.3g} away from them, {e_c[:, near].mean():.3g} within "
        f"{w} samples of them (measured, no target)"
    )
    all_set = (
        f"{len(use)} R-LASA SPD shapes, demo 0 + mirror ({len(ss)} samples/cycle), one period, "
        f"{PAPER_TEXT}"
    )
    c_set = f"letter-C SPD profile (public) + mirror, {nc} samples, {cycles} periods, {PAPER_TEXT}"
    report.add(
        paper_row("6", "SPD-pDMP mean error, mean over shapes", all_set, metric,
            float(np.mean(res["p"])), None, float(np.mean(res["d"])), 0.008,
            "public data; held to the paper's 0.008"),
        paper_row("6", "SPD-pDMP + transport mean error, mean over shapes", all_set, metric,
            float(np.mean(res["pt"])), None, float(np.mean(res["dt"])), 0.006,
            "held to the paper's 0.006"),
        paper_row("6", "Cholesky pDMP mean error, mean over shapes", all_set, metric,
            float(np.mean(res["c"])), None, None, None, "baseline on the same data"),
        Row("6", "SPD-pDMP mean error, letter C", c_set, metric, float(e_lc.mean()), None,
            float(e_lcd.mean()), None, cusp),
        Row("6", "SPD-pDMP max error, letter C", c_set, metric, float(e_lc.max()), None,
            float(e_lcd.max()), None, "see above"),
        paper_row("6", "Cholesky pDMP mean error, letter C", c_set, metric,
            float(e_lcc.mean()), None, None, None, "baseline on the same data"),
    )  # fmt: skip
    report.sections.append(
        "## Fig. 6: SPD-pDMP along a Cartesian path\n\n"
        "The paper's letter-B covariance profile is not public (nor is a letter B among the "
        "public data). Ours is of the same kind: a closed letter-B-like path (spine, two bowls, "
        f"10 Fourier harmonics, {n} samples, 10 s per period) with a 2 x 2 SPD matrix along it "
        "(eigenvalues 0.3 to 2) whose long axis turns once per period, as the B's tangent does "
        f"(a variant exactly along the tangent is measured in the table). Errors over {cycles} "
        "period(s). "
        f"Also run on every public R-LASA SPD shape ({len(use)}) and on the public letter-C "
        "profile.\n\n![Fig. 6](figures/fig6_spd_pdmp.png)\n"
    )
