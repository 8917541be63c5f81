"""Figure 8: sawing with stiffness from the collaboration table."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.patches import Patch

from rpdmp.collaboration import CollaborationTable

from .common import COMP, PAPER_TEXT, Array, Report, Row, new_figure, save, spd_dist, stiffness_rows
from .demos import fit_skill, learned_at_demo_phase, sim_api, stored_demo, sym6

PHASE_COLOURS = {
    ("near_robot", "toward_robot"): ("#fde0dd", "near robot, toward robot: decreasing"),
    ("near_robot", "toward_human"): ("#e5f5e0", "near robot, toward human: compliant"),
    ("near_human", "toward_human"): ("#deebf7", "near human, toward human: compliant"),
    ("near_human", "toward_robot"): ("#fff7bc", "near human, toward robot: increasing"),
}


def shade_phases(ax: Any, t: Array, zone: Array, direction: Array) -> None:
    key = np.array([f"{z}|{d}" for z, d in zip(zone, direction, strict=True)])
    cuts = np.concatenate([[0], np.flatnonzero(key[1:] != key[:-1]) + 1, [len(key)]])
    for a, b in itertools.pairwise(cuts):
        z, d = key[a].split("|")
        colour = PHASE_COLOURS.get((z, d))
        if colour:
            ax.axvspan(t[a], t[min(b, len(t) - 1)], color=colour[0], linewidth=0)


def capture_hooks(tasks: Any) -> tuple[Any, list[dict[str, Any]]]:
    frames: list[dict[str, Any]] = []
    return tasks.RunHooks(publish=frames.append, publish_every=10), frames


def frames_arrays(frames: list[dict[str, Any]]) -> dict[str, Array]:
    st = [f["scene_state"] for f in frames]
    return {
        "t": np.array([f["time"] for f in frames]) - frames[0]["time"],
        "s": np.array([x["saw_position"] for x in st]),
        "v": np.array([x["saw_velocity"] for x in st]),
        "force": np.array([x["partner_force"] for x in st]),
        "K": np.array([f["stiffness"] for f in frames], dtype=float),
    }


def recorded_saw(demo: Any) -> dict[str, Any]:
    """Saw position along the task axis and stiffness of a stored sawing recording."""
    from app.sim.scenes import SawParams

    par = SawParams()
    axis = np.array([math.cos(par.axis_angle), math.sin(par.axis_angle), 0.0])
    s = (np.asarray(demo.position) - np.asarray(par.grip)) @ axis
    t = np.asarray(demo.t, dtype=float)
    return {"t": t, "s": s, "v": np.gradient(s, t), "force": None, "K": demo.stiffness}


def fig8(out: Path, report: Report, quick: bool) -> None:
    tasks = sim_api()
    taught_periods = 2 if quick else 4  # strokes demonstrated
    periods = 2 if quick else 6  # strokes replayed
    rate = 0.5  # the partner's rate (Hz)
    stored = stored_demo("saw") if quick else None
    if stored is not None:  # the quick run replays the sample recording instead of teaching
        demo, source = stored
        taught = recorded_saw(demo)
        taught_periods = round(float(demo.duration_s) * rate)
    else:
        hooks, frames = capture_hooks(tasks)
        demo = tasks.teach_scripted("saw", taught_periods, seed=0, hooks=hooks)
        taught = frames_arrays(frames)
        source = f"the robot sawing {taught_periods} strokes with the partner under the table"
    skill = fit_skill(demo, paper=True)
    hooks2, frames2 = capture_hooks(tasks)
    _, rep = tasks.replay_skill(skill, "saw", periods, hooks=hooks2)
    replay = frames_arrays(frames2)
    skill_d = fit_skill(demo, paper=False)  # the defaults: fitted, not replayed (time)
    table = CollaborationTable.default()
    k_learn, ok = learned_at_demo_phase(skill, "stiffness")
    k_err = spd_dist(k_learn[ok], np.asarray(demo.stiffness)[ok])
    kd_learn, okd = learned_at_demo_phase(skill_d, "stiffness")
    kd_err = spd_dist(kd_learn[okd], np.asarray(demo.stiffness)[okd])
    dt_t = float(taught["t"][1] - taught["t"][0])
    taught_rep = tasks.saw_report(taught["s"], np.zeros(1), dt_t, np.asarray(taught["K"]))
    ratio = rep["stroke_amplitude_m"] / taught_rep["stroke_amplitude_m"]

    fig, ax = new_figure(3, 2, 13.0, 8.0)
    for col, (run, title) in enumerate(
        ((taught, "sawing with the state-to-action table (the demonstration)"),
         (replay, "replay of the learned skill (SPD-pDMP stiffness)"))
    ):  # fmt: skip
        tr = table.trace(run["t"], run["s"], run["v"])
        for r in range(3):
            shade_phases(ax[r, col], run["t"], tr.zone, tr.direction)
        ax[0, col].plot(run["t"], run["s"], color="k")
        ax[0, col].set(title=title, ylabel="saw position along the task axis (m)")
        if run["force"] is None:
            ax[1, col].text(0.5, 0.5, "not in the stored recording", ha="center",
                            transform=ax[1, col].transAxes)  # fmt: skip
        else:
            ax[1, col].plot(run["t"], run["force"], color="tab:purple")
        ax[1, col].set(ylabel="partner's force on the saw (N)")
        for i, (name, v) in enumerate(sym6(run["K"]).items()):
            if name in ("Kxz", "Kyz"):
                continue
            label = "Kxx = Kyy" if name == "Kxx" else name
            if name == "Kyy":
                continue  # equal to Kxx: the task frame is at 45 deg about z
            ax[2, col].plot(run["t"], v, color=COMP[i], label=label)
        ax[2, col].set(ylabel="stiffness (N/m)", xlabel="time (s)")
        ax[2, col].legend(fontsize=7, ncol=4, loc="upper right")
    handles = [Patch(color=c, label=lbl) for c, lbl in PHASE_COLOURS.values()]
    fig.legend(handles=handles, fontsize=8, loc="lower center", ncol=4, title="table phase")
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.suptitle(
        f"Collaborative sawing with the simulated partner ({taught_periods} strokes taught, "
        f"{periods} replayed, {rate:g} Hz); "
        f"task frame 45 deg about z; skill {PAPER_TEXT}",
        fontsize=9,
    )
    save(fig, out, "fig8_sawing.png", report, "Fig. 8: collaborative sawing", bottom=0.07)
    setting = (
        f"simulated saw with partner, {taught_periods} strokes taught, {periods} replayed, "
        f"Skill {PAPER_TEXT}"
    )
    eig = np.linalg.eigvalsh(replay["K"])[:, 0]
    report.add(*stiffness_rows("8", setting, skill, skill_d, k_err, kd_err))
    report.add(
        Row("8", "stroke of the replay vs the table's: deviation of the ratio from 1", setting, "",
            abs(ratio - 1.0), None, None, 0.25 if quick else 0.1,
            "the learned stiffness saws as far as the table did (the paper shows plots); "
            + ("target 0.25 in the quick run: 2 strokes taught are not yet steady" if quick
               else "target 10 %")),
        Row("8", "smallest stiffness eigenvalue in the replay", setting, "N/m",
            float(eig.min()), None, None, 0.0, "every commanded stiffness SPD (lower bound)"),
    )  # fmt: skip
    report.rows[-1].at_least = True
    report.sections.append(
        "## Fig. 8: collaborative sawing\n\n"
        "The paper saws with a person; ours with the simulated partner of the studio (pulling "
        f"at {rate:g} Hz). The demonstration is {source}, the paper's state-to-action table "
        "(shaded: saw near the robot or the human, moving toward either); the skill "
        "learns the table's stiffness profile with SPD-pDMP and is replayed with the partner. "
        "Only x/y stiffness is modulated (task frame 45 deg about z), z holds the contact."
        "\n\n![Fig. 8](figures/fig8_sawing.png)\n"
    )


# ============================================================================ speed
