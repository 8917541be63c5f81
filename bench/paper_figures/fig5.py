"""Figure 5: a rotation-matrix cycle."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from rpdmp.manifolds import SO3

from .common import (
    COMP,
    DEMO_STYLE,
    DPI,
    PAPER_TEXT,
    REPRO_STYLE,
    TWO_PI,
    Report,
    angular_velocity,
    default_dmp,
    demo_repro_legend,
    matrix_from_quat,
    paper_dmp,
    paper_row,
    quat_from_matrix,
    rollout_cycles,
    rot_angle,
    save,
    synthetic_orientation,
)


def fig5(out: Path, report: Report, quick: bool) -> None:
    q, dt = synthetic_orientation(500 if quick else 1000)
    n = len(q)
    rm = matrix_from_quat(q)
    so3 = SO3()
    m = paper_dmp(so3).fit(rm, dt)
    md = default_dmp(so3).fit(rm, dt)
    rep = rollout_cycles(m, n, 1)
    e = rot_angle(rep, rm)
    ed = rot_angle(rollout_cycles(md, n, 1), rm)
    # angular velocity of matrices: through quaternions of the same rotations
    qr = quat_from_matrix(rep)
    w_demo = angular_velocity(q, dt, True)
    w_rep = angular_velocity(qr, dt, False)
    t = np.arange(n) * dt

    w_def = angular_velocity(quat_from_matrix(rollout_cycles(md, n, 1)), dt, False)
    fig = plt.figure(figsize=(14.0, 4.2), dpi=DPI)
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    u = TWO_PI * np.arange(n) / n
    path = np.stack([np.cos(u), np.sin(u), 0.3 * np.sin(2 * u)], -1)
    ax3.plot(*path.T, color="0.6", linewidth=0.8)
    for i in range(0, n, n // 16):
        for j, col in enumerate(("tab:red", "tab:green", "tab:blue")):
            for mats, style in ((rm, DEMO_STYLE), (rep, REPRO_STYLE)):
                tip = path[i] + 0.25 * mats[i][:, j]
                ax3.plot(*np.stack([path[i], tip]).T, color=col, **style)
    ax3.set(xlabel="x", ylabel="y", zlabel="z")
    ax3.set_title("frames along the motion (x red, y green, z blue)", fontsize=9)
    ax3.set_box_aspect((1, 1, 0.5))
    demo_repro_legend(ax3, loc="upper left")
    for col, (w_r, label) in enumerate(((w_rep, "paper setting"), (w_def, "library defaults"))):
        ax = fig.add_subplot(1, 3, 2 + col)
        for i, name in enumerate("xyz"):
            ax.plot(t, w_demo[:, i], color=COMP[i], **DEMO_STYLE, label=f"ω_{name}")
            ax.plot(t, w_r[:, i], color=COMP[i], **REPRO_STYLE)
        ax.set(title=f"angular velocity ({label})", xlabel="time (s)", ylabel="rad/s")
        ax.legend(fontsize=7, ncol=3, loc="upper center")
        ax.set_ylim(top=ax.get_ylim()[1] + 0.8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Rot-pDMP on SO(3) ({PAPER_TEXT}), one period", fontsize=9)
    save(fig, out, "fig5_rot_pdmp.png", report, "Fig. 5: Rot-pDMP")
    setting = f"synthetic orientation as rotation matrices, {n} samples, {PAPER_TEXT}"
    report.add(
        paper_row("5", "Rot-pDMP mean error, one period", setting, "rotation angle (rad)",
            float(e.mean()), None, float(ed.mean()), 0.016,
            "the paper gives no Rot-pDMP number; held to its Quat-pDMP 0.008 as a rotation "
            "angle (2 x 0.008)"),
        paper_row("5", "Rot-pDMP max error, one period", setting, "rotation angle (rad)",
            float(e.max()), None, float(ed.max()), 0.102, "2 x the Quat-pDMP max 0.051"),
    )  # fmt: skip
    report.sections.append(
        "## Fig. 5: Rot-pDMP\n\nThe same synthetic orientation as rotation matrices, encoded on "
        "SO(3) (Lie-group form). Frames are drawn along a closed path for readability (the "
        "path is not part of the data).\n\n![Fig. 5](figures/fig5_rot_pdmp.png)\n"
    )
