"""Figure 7: drilling, learned from a stored simulation demonstration."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from .common import (
    COMP,
    DEMO_STYLE,
    N_BASIS,
    PAPER_TEXT,
    PLOT_POINTS,
    REPRO_STYLE,
    TWO_PI,
    Report,
    Row,
    new_figure,
    quat_dist,
    save,
    spd_dist,
    stiffness_rows,
)
from .demos import fit_skill, learned_at_demo_phase, sim_api, stored_demo, sym6


def fig7(out: Path, report: Report, quick: bool) -> None:
    tasks = sim_api()
    turns = 1 if quick else 10  # turns replayed
    stored = stored_demo("drill") if quick else None
    if stored is not None:  # the quick run replays the sample recording instead of teaching
        demo, source = stored
        taught = round(float(demo.duration_s) / 2.5)
    else:
        taught = 4  # turns demonstrated
        demo = tasks.teach_scripted("drill", taught, seed=0)
        source = f"a scripted teacher turns the handwheel {taught} times through a virtual hand"
    skill = fit_skill(demo, paper=True)
    ex, rep = tasks.replay_skill(skill, "drill", turns)
    skill_d = fit_skill(demo, paper=False)  # the defaults: fitted, not replayed (time)
    dt = tasks.REPLAY_DT
    m = len(ex.t)
    ref = skill.rollout(m, dt=dt)
    t = np.arange(m) * dt
    k_learn, ok = learned_at_demo_phase(skill, "stiffness")
    k_des = np.asarray(demo.stiffness)
    k_err = spd_dist(k_learn[ok], k_des[ok])
    kd_learn, okd = learned_at_demo_phase(skill_d, "stiffness")
    kd_err = spd_dist(kd_learn[okd], k_des[okd])

    fig, ax = new_figure(2, 3, 16.0, 7.6)
    st = max(1, m // PLOT_POINTS)  # plot at most about PLOT_POINTS points per line
    sd = max(1, len(demo.t) // PLOT_POINTS)
    for i, name in enumerate("xyz"):
        ax[0, 0].plot(t[::st], ref["position"][::st, i], color=COMP[i], **DEMO_STYLE, label=name)
        ax[0, 0].plot(t[::st], ex.position[::st, i], color=COMP[i], **REPRO_STYLE)
    ax[0, 0].set(title=f"position, {turns} turn(s): learned dashed, executed solid",
                 xlabel="time (s)", ylabel="m")  # fmt: skip
    ax[0, 0].legend(fontsize=7, ncol=3, loc="center right")
    q_ref = ref["orientation"]
    q_ex = np.where(np.sum(ex.orientation * q_ref, -1, keepdims=True) < 0, -1, 1) * ex.orientation
    for i, name in enumerate("wxyz"):
        ax[0, 1].plot(t[::st], q_ref[::st, i], color=COMP[i], **DEMO_STYLE, label=f"q_{name}")
        ax[0, 1].plot(t[::st], q_ex[::st, i], color=COMP[i], **REPRO_STYLE)
    ax[0, 1].set(title="orientation: learned dashed, executed solid", xlabel="time (s)",
                 ylabel="quaternion component")  # fmt: skip
    ax[0, 1].legend(fontsize=7, ncol=4, loc="upper right")
    ax[0, 1].set_ylim(top=ax[0, 1].get_ylim()[1] + 0.1)
    pe = np.linalg.norm(ref["position"] - ex.position, axis=-1)
    oe = np.degrees(2.0 * quat_dist(q_ref, ex.orientation))
    ax[0, 2].plot(t[::st], 1e3 * pe[::st], color="k", label="position (mm)")
    ax[0, 2].plot(t[::st], oe[::st], color="tab:purple", label="orientation (deg)")
    ax[0, 2].set(title="tracking error, executed vs learned", xlabel="time (s)",
                 ylabel="mm / deg")  # fmt: skip
    ax[0, 2].legend(fontsize=7)
    td = demo.t
    for col, (kl, okl, label) in enumerate(
        ((k_learn, ok, f"paper setting: N = {N_BASIS}, LWR"),
         (kd_learn, okd, "defaults: N = 30, least squares"))
    ):  # fmt: skip
        a_ = ax[1, col]
        for i, (name, v) in enumerate(sym6(k_des).items()):
            a_.plot(td[::sd], v[::sd], color=COMP[i], **DEMO_STYLE, label=name)
            keep = np.flatnonzero(okl)[::sd]
            a_.plot(td[keep], sym6(kl)[name][keep], color=COMP[i], **REPRO_STYLE)
        a_.set(title=f"stiffness ({label})",
               xlabel="demonstration time (s)", ylabel="N/m")  # fmt: skip
        a_.legend(fontsize=7, ncol=6, loc="upper center")
        a_.set_ylim(top=a_.get_ylim()[1] + 600)
    # x-z stiffness ellipses over one period
    n_per = round(skill.period_ / dt)
    one = skill.rollout(n_per, dt=dt)
    one_d = skill_d.rollout(n_per, dt=skill.period_ / n_per)
    phase = np.asarray(skill.demo_phase_)
    valid = np.flatnonzero(np.isfinite(phase))
    cycles_used = max(int(skill.fit_report_["n_cycles"]), 1)
    cand = valid[-len(valid) // cycles_used :]  # the last demonstrated cycle
    ax[1, 2].plot(one["position"][:, 0], one["position"][:, 2], color="0.5", linewidth=0.8)
    scale = 0.015 / 3000.0  # 3000 N/m drawn as 1.5 cm
    for j in range(8):
        k = j * n_per // 8
        ph = TWO_PI * k / n_per
        di = cand[np.argmin(np.abs(np.angle(np.exp(1j * (phase[cand] - ph)))))]
        c = one["position"][k, [0, 2]]
        for kk, style, colour in (
            (k_des[di], DEMO_STYLE, "tab:blue"),
            (one["stiffness"][k], REPRO_STYLE, "tab:red"),
            (one_d["stiffness"][k], {"linestyle": ":", "linewidth": 1.4}, "tab:green"),
        ):
            sub = kk[np.ix_([0, 2], [0, 2])]
            lam, vec = np.linalg.eigh(sub)
            ax[1, 2].add_patch(
                Ellipse(
                    (c[0], c[1]),
                    2 * scale * lam[1],
                    2 * scale * lam[0],
                    angle=math.degrees(math.atan2(vec[1, 1], vec[0, 1])),
                    fill=False,
                    color=colour,
                    **style,
                )
            )
    ax[1, 2].set_aspect("equal")
    ax[1, 2].autoscale_view()
    ax[1, 2].set(title="x-z stiffness ellipses, one period",
                 xlabel="x (m); axes 1.5 cm = 3000 N/m", ylabel="z (m)")  # fmt: skip
    ax[1, 2].legend(
        handles=[
            plt.Line2D([], [], color="tab:blue", **DEMO_STYLE, label="desired"),
            plt.Line2D([], [], color="tab:red", **REPRO_STYLE, label="learned, paper setting"),
            plt.Line2D([], [], color="tab:green", linestyle=":", label="learned, defaults"),
        ],
        fontsize=7,
    )
    for a_ in ax.ravel():
        a_.grid(alpha=0.3)
    fig.suptitle(
        f"Drilling in the simulation (Panda, PyBullet, Cartesian impedance): {taught} turns "
        f"taught, {turns} replayed; skill {PAPER_TEXT}. Stiffness: desired (the drilling "
        "profile) dashed, learned solid.",
        fontsize=9,
    )
    save(fig, out, "fig7_drilling.png", report, "Fig. 7: drilling in the simulation")
    setting = (
        f"simulated drill, scripted teacher ({taught} turns), replay {turns} turns, "
        f"Skill {PAPER_TEXT}"
    )
    report.add(*stiffness_rows("7", setting, skill, skill_d, k_err, kd_err))
    report.add(
        Row("7", "position tracking, mean (executed vs learned)", setting, "mm",
            1e3 * rep["mean_position_error_m"], None, None, 5.0,
            "the paper shows tracking only as a plot; target: 5 mm"),
        Row("7", "position tracking, max", setting, "mm", 1e3 * rep["max_position_error_m"],
            None, None, 15.0, "target: 15 mm"),
        Row("7", "orientation tracking, mean", setting, "deg",
            rep["mean_orientation_error_deg"], None, None, 3.0, "target: 3 deg"),
        Row("7", "turns commanded minus turns done", setting, "turns",
            rep["commanded_turns"] - rep["wheel_turns"], None, None, 0.02,
            "every commanded turn done"),
    )  # fmt: skip
    report.sections.append(
        "## Fig. 7: drilling in the simulation\n\n"
        "The paper's drilling runs on a real robot; ours in the studio's simulation (Panda in "
        f"PyBullet under Cartesian impedance control): {source}; the stiffness is the "
        "drilling profile "
        "(k_max = 3000 N/m, k_min = 300 N/m) of the recorded poses, one Skill is fitted to "
        f"position, orientation and stiffness ({PAPER_TEXT}) and replayed for {turns} turns. "
        "Learned = `Skill.rollout`, executed = the robot.\n\n![Fig. 7](figures/fig7_drilling.png)\n"
    )
