"""Figures 2 and 3: a unit-quaternion cycle, learned, and against the baseline."""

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
    REASON_TEXT,
    REPRO_STYLE,
    Report,
    Row,
    angular_velocity,
    default_dmp,
    derivative,
    err_stats,
    lstsq_wide_dmp,
    new_figure,
    paper_dmp,
    paper_row,
    quat_dist,
    rollout_cycles,
    save,
    synthetic_orientation,
)


def fig2_fig3(out: Path, report: Report, quick: bool) -> None:
    q, dt = synthetic_orientation(500 if quick else 1000)
    n = len(q)
    s3 = UnitQuaternion()
    models = {
        "paper": paper_dmp(s3).fit(q, dt),
        "paper_transport": paper_dmp(s3, True).fit(q, dt),
        "defaults": default_dmp(s3).fit(q, dt),
        "defaults_transport": default_dmp(s3, True).fit(q, dt),
        "lstsq_wide": lstsq_wide_dmp(s3).fit(q, dt),
    }
    cycles = 2
    roll = {k: rollout_cycles(m, n, cycles) for k, m in models.items()}
    errs = {k: quat_dist(r.reshape(cycles, n, 4), q[None]) for k, r in roll.items()}
    base = NormalizedQuaternionDMP(**PAPER).fit(q, dt)  # type: ignore[arg-type]
    base_d = NormalizedQuaternionDMP().fit(q, dt)
    raw = base.rollout_raw(n * cycles)
    b_roll = base.rollout(n * cycles)
    b_err = quat_dist(b_roll.reshape(cycles, n, 4), q[None])
    bd_roll_err = quat_dist(base_d.rollout(n * cycles).reshape(cycles, n, 4), q[None])
    bd_err = bd_roll_err[:1]

    # ---- Fig. 2: components, angular velocity and acceleration (one period demo, 2 repro)
    tr = np.arange(n * cycles) * dt
    qd = np.tile(q, (cycles, 1))
    w_demo = np.tile(angular_velocity(q, dt, True), (cycles, 1))
    a_demo = np.tile(derivative(angular_velocity(q, dt, True), dt, True), (cycles, 1))
    fig, ax = new_figure(2, 3, 13.0, 6.4)
    for r, (key, label) in enumerate((("paper", "paper setting"), ("defaults", "defaults"))):
        rep = roll[key]
        w_rep = angular_velocity(rep, dt, False)
        a_rep = derivative(w_rep, dt, False)
        for i, name in enumerate("wxyz"):
            ax[r, 0].plot(tr, qd[:, i], color=COMP[i], **DEMO_STYLE, label=f"q_{name}")
            ax[r, 0].plot(tr, rep[:, i], color=COMP[i], **REPRO_STYLE)
        for i, name in enumerate("xyz"):
            ax[r, 1].plot(tr, w_demo[:, i], color=COMP[i], **DEMO_STYLE, label=f"ω_{name}")
            ax[r, 1].plot(tr, w_rep[:, i], color=COMP[i], **REPRO_STYLE)
            ax[r, 2].plot(tr, a_demo[:, i], color=COMP[i], **DEMO_STYLE, label=f"α_{name}")
            ax[r, 2].plot(tr[2:-2], a_rep[2:-2, i], color=COMP[i], **REPRO_STYLE)
        ax[r, 0].set(title=f"unit quaternion ({label})", xlabel="time (s)", ylabel="component")
        ax[r, 1].set(title=f"angular velocity ({label})", xlabel="time (s)", ylabel="rad/s")
        ax[r, 2].set(title=f"angular acceleration ({label})", xlabel="time (s)",
                     ylabel="rad/s²")  # fmt: skip
        for a_ in ax[r]:
            a_.legend(fontsize=7, ncol=4, loc="upper right")
            a_.grid(alpha=0.3)
        ax[r, 0].set_ylim(top=ax[r, 0].get_ylim()[1] + 0.3)
    fig.suptitle(
        f"Quat-pDMP on a synthetic orientation ({n} samples per period, dt = {1e3 * dt:g} ms, "
        "alpha_z = "
        "48, beta_z = 12, N = 20): demonstration dashed, reproduction solid, two periods.\n"
        "Paper setting: LWR, h = 2.5 N (its ripple shows in the derivatives); library "
        "defaults: least squares, h = N.",
        fontsize=9,
    )
    save(fig, out, "fig2_quat_pdmp.png", report, "Fig. 2: Quat-pDMP on a synthetic orientation")

    # ---- Fig. 3: distance to the demo, baseline norm before normalisation
    fig, ax = new_figure(1, 2, 11.0, 3.6)
    curves = (
        (errs["paper"], "Quat-pDMP", {"linewidth": 2.4, "color": "tab:blue"}),
        (errs["paper_transport"], "Quat-pDMP + transport",
         {"linewidth": 1.2, "linestyle": "--", "color": "tab:orange"}),
        (b_err, "classical pDMP + normalisation",
         {"linewidth": 1.0, "linestyle": ":", "color": "k"}),
        (errs["defaults"], "Quat-pDMP, library defaults", {"linewidth": 1.2, "color": "tab:red"}),
        (bd_roll_err, "classical pDMP + normalisation, library defaults",
         {"linewidth": 1.0, "linestyle": ":", "color": "tab:purple"}),
    )  # fmt: skip
    for e_, label, style in curves:
        ax[0, 0].semilogy(tr, np.maximum(e_.ravel(), 1e-9), label=label, **style)
    ax[0, 0].set(
        title="distance to the demonstration", xlabel="time (s)", ylabel="arccos|q·q_demo| (rad)"
    )
    ax[0, 0].set_ylim(1e-9, 1.0)
    ax[0, 0].legend(fontsize=7, loc="lower right")
    ax[0, 0].grid(alpha=0.3, which="both")
    norm = np.linalg.norm(raw, axis=-1)
    norm_d = np.linalg.norm(base_d.rollout_raw(n * cycles), axis=-1)
    ax[0, 1].plot(tr, norm, color="k", label="||q|| of the classical pDMP (paper setting)")
    ax[0, 1].plot(tr, norm_d, color="tab:purple", label="||q|| of the classical pDMP (defaults)")
    ax[0, 1].axhline(1.0, color="k", linewidth=0.8, linestyle=":", label="unit norm")
    ax[0, 1].set(title="baseline before normalisation", xlabel="time (s)", ylabel="||q||")
    ax[0, 1].set_ylim(float(norm.min()) - 0.004, 1.0015)
    ax[0, 1].legend(fontsize=7, loc="lower center", ncol=2)
    ax[0, 1].grid(alpha=0.3)
    fig.suptitle(
        f"Quat-pDMP vs the baseline ({PAPER_TEXT}, {n} samples, dt = {1e3 * dt:g} ms)", fontsize=9
    )
    save(fig, out, "fig3_quat_vs_baseline.png", report, "Fig. 3: Quat-pDMP vs the baseline")

    setting = f"synthetic orientation, {n} samples/period, {PAPER_TEXT}"
    metric = "S^3 distance arccos|q1.q2| (rad)"
    p_mean, p_max = err_stats(errs["paper"][0])
    d_mean, d_max = err_stats(errs["defaults"][0])
    pt_mean, pt_max = err_stats(errs["paper_transport"][0])
    dt_mean, dt_max = err_stats(errs["defaults_transport"][0])
    bm = float(b_err[0].mean())
    report.add(
        paper_row("2", "Quat-pDMP mean error, one period", setting, metric, p_mean, 0.008, d_mean,
            0.008),
        paper_row("2", "Quat-pDMP max error, one period", setting, metric, p_max, 0.051, d_max,
            0.051),
        paper_row("2", "Quat-pDMP + transport mean error", setting, metric, pt_mean, 0.007, dt_mean,
            0.007),
        paper_row("2", "Quat-pDMP + transport max error", setting, metric, pt_max, 0.047, dt_max,
            0.047),
        paper_row("3", "classical pDMP + normalisation mean error", setting, metric, bm, 0.0091,
            float(bd_err.mean()), 0.0091),
        paper_row("3", "baseline: largest deviation of the norm from 1 before normalisation",
            setting, "",
            float(np.max(np.abs(norm - 1.0))), None, None, None,
            "the classical DMP leaves S^3; normalisation hides it"),
        Row("2", "Quat-pDMP mean error, LWR replaced by least squares", setting, metric,
            float(errs["lstsq_wide"][0].mean()), None, None, None, REASON_TEXT),
        paper_row("3", "Quat-pDMP error cycle 2 / cycle 1", setting, "ratio",
            float(errs["paper"][1].mean() / errs["paper"][0].mean()), None,
            float(errs["defaults"][1].mean() / errs["defaults"][0].mean()), 1.05,
            "the paper: error does not grow with the cycles"),
    )  # fmt: skip
    report.sections.append(
        "## Fig. 2 and Fig. 3: Quat-pDMP on a synthetic orientation\n\n"
        "The paper's synthetic orientation is not public. Ours is of the same kind: one period "
        f"of {n} samples over 2 s (dt = {1e3 * dt:g} ms), three harmonics of a rotation vector "
        "(about 0.7 rad either side) about a tilted mean orientation. "
        f"Setting: {PAPER_TEXT}; errors over the first period of a rollout started at the "
        f"first demonstrated sample, in {metric}. On this smooth cycle the baseline's error "
        f"after normalisation ({float(bd_err.mean()):.2g} at the defaults) is close to "
        f"Quat-pDMP's ({d_mean:.2g}): normalisation hides how far the classical DMP left S^3 "
        f"(its norm is off by up to {float(np.max(np.abs(norm_d - 1.0))):.2g} at the "
        f"defaults, {float(np.max(np.abs(norm - 1.0))):.2g} at the paper setting).\n\n"
        "![Fig. 2](figures/fig2_quat_pdmp.png)\n\n"
        "![Fig. 3](figures/fig3_quat_vs_baseline.png)\n"
    )


# ============================================================================ Fig. 4
