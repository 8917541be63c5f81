"""Online learning (``rpdmp.OnlineSkill``): convergence, shape against the batch fit, cost,
hand-over.

Run: ``.venv/bin/python bench/bench_online.py [--seeds 3] [--sim]`` (about a minute; ``--sim``
adds the simulated drill and saw hand-overs, about two minutes more per seed).

Recordings: :func:`rpdmp.testing.realistic_recording` without rest or approach (the learner
starts with the motion), mean period 1.6 s, rate wavering by 10 %, noise and tremor 5 % of the
cycle's size, 250 Hz, position + quaternion + SPD(3) stiffness. The learner's only prior is
``period_guess = 2 x`` the true period (the warm start does not use it). Rows:

- *period after 3 cycles*: at the sample where the true phase reaches 3 cycles, the learner's
  period (mean of its last two cycle durations) against the true duration of the last cycle
  (the wavering rate changes it from cycle to cycle), and the oscillator's ``2 pi / omega``
  against the true instantaneous period; relative errors. Target: < 3 %;
- *phase after 5 cycles*: the oscillator's phase minus the true phase, after removing their
  constant offset (the learner's phase origin is its own), over every sample after 5 true
  cycles; RMS and max (rad). Target: RMS < 0.1 rad;
- *shape error, online / batch*: the skill of ``to_skill()`` after 5 cycles and
  ``Skill.fit`` of the same 5 cycles, each evaluated on the samples of cycles 3-5 at the
  phase it assigned them (the online one: the oscillator's phase when the sample came),
  mean distance per channel (position m, orientation rad, stiffness N/m Frobenius). Target:
  online within 1.5 x batch;
- *update cost*: one ``update`` with pose + SPD(3) stiffness, 30 basis functions, after the
  warm start; median and 90th percentile of 2000 calls (us, wall clock) and the median CPU
  time of the calling thread (what the call costs when the machine is shared). Target:
  < 100 us;
- *hand-over jump*: the skill handed over with ``hand_over`` at the current sample (its state
  on the learned cycle, the hand's offset from the cycle decaying to zero): the distance from
  the hand to the first reference (0), and the first step's motion and the largest step's over
  the next 2 periods at 2 ms, against the largest per-step motion of the learned cycle at 2 ms
  (the skill's rollout over 3 periods)
  (each in the channel manifold's metric), per channel. For comparison, the first step of
  ``start_state`` at the hand (the attractor pulls the hand's noisy sample toward the cycle);
- *wheelchair*: the recorded wheelchair propulsion (``tests/wheelchair.py``; data in
  ``$RPDMP_SHARED_DATA/wheelchair-propulsion``, the rows are skipped without it), each hand's
  pose at 70 Hz fed as it comes (frames with a marker missing left out). The online period
  (``skill_period``: the mean of the last two cycles' durations) after 5 cycles against the
  median stroke of the whole recording and against the last two strokes before it (strokes:
  peaks of the hand's main coordinate, counted without the library; the person slows from
  0.49 s to 0.57 s a stroke, so the median is not the stroke of any one moment), and after
  every cycle (RMS); the oscillator's ``2 pi / omega`` beside it. Target: within 3 % of the
  last two strokes;
- ``--sim``: the drill in the simulation: a scripted person drags 4 turns (the teaching
  session's own drag guide, 50 Hz), hands over, the robot turns 5 more under impedance
  control of the online skill, then the person takes the arm back for one more turn. The
  distance of every robot sample from the positions of the last demonstrated cycle. Then the
  saw: 4 strokes dragged (the partner pulls 20 N for half of its own 2 s cycle, on its own
  clock), 6 robot periods, with each hand-over stiffness (``app.sim.online.HANDOVER_STIFFNESS``):
  "table" (the default: the state-to-action table on the saw's live state), "learned" (the
  online skill's stiffness channel, the table's as recorded) and "taught" (the person's hand,
  2000 N/m, which never yields). Per mode: the whole strokes of the saw after the hand-over,
  their period and amplitude against the taught strokes' (median per run), the robot's mean
  stiffness along the saw while the saw goes toward the partner and while it comes back (the
  table: compliant, then stiff), and while the partner pulls or not; the distance from the
  last taught stroke. PASS/FAIL for the table's mode.

Each cell is the worst over ``--seeds`` seeds.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rpdmp import OnlineSkill, Skill
from rpdmp import errors as fit_errors
from rpdmp.testing import realistic_recording

TWO_PI = 2.0 * math.pi
CHANNELS = ("position", "orientation", "stiffness")


def recording(seed: int, n_cycles: int = 8) -> Any:
    return realistic_recording(
        n_cycles,
        period=1.6,
        rate_wobble=0.10,
        noise=0.05,
        rest_s=0.0,
        approach_s=0.0,
        retreat_s=0.0,
        stiffness=True,
        seed=seed,
    )


def feed(learner: OnlineSkill, rec: Any, i: int) -> Any:
    assert rec.stiffness is not None
    return learner.update(
        float(rec.t[i]),
        position=rec.position[i],
        orientation=rec.orientation[i],
        stiffness=rec.stiffness[i],
    )


def true_cycle_duration(rec: Any, i: int) -> float:
    """Duration of the true cycle that ends at sample i."""
    ph = rec.phase
    target = ph[i] - TWO_PI
    j = int(np.searchsorted(ph[: i + 1], target))
    j = max(1, min(j, i))
    # interpolate the time at which the phase was ``target``
    t_start = float(np.interp(target, ph[j - 1 : j + 1], rec.t[j - 1 : j + 1]))
    return float(rec.t[i]) - t_start


def true_rate(rec: Any, i: int) -> float:
    return float((rec.phase[i + 1] - rec.phase[i - 1]) / (rec.t[i + 1] - rec.t[i - 1]))


def run_seed(seed: int) -> dict[str, float]:
    rec = recording(seed)
    n = rec.t.size
    learner = OnlineSkill(period_guess=2.0 * rec.period, n_basis=30)
    phases = np.full(n, np.nan)
    out: dict[str, float] = {}
    i3 = int(np.searchsorted(rec.phase, 3 * TWO_PI))
    i5 = int(np.searchsorted(rec.phase, 5 * TWO_PI))
    skill5 = None
    for i in range(n):
        st = feed(learner, rec, i)
        phases[i] = st.phase
        if i == i3:
            last = st.cycle_periods[-1]
            out["period_3_cycle"] = abs(last - true_cycle_duration(rec, i)) / true_cycle_duration(
                rec, i
            )
            out["period_3_inst"] = abs(TWO_PI / st.omega - TWO_PI / true_rate(rec, i)) / (
                TWO_PI / true_rate(rec, i)
            )
            out["period_3_mean"] = abs(st.period - rec.period) / rec.period
        if i == i5:
            skill5 = learner.to_skill()
    # phase error after 5 cycles, constant offset removed
    sel = np.arange(i5, n - 1)
    diff = np.angle(np.exp(1j * (phases[sel] - rec.phase[sel])))
    offset = float(np.angle(np.mean(np.exp(1j * diff))))
    err = np.angle(np.exp(1j * (diff - offset)))
    out["phase_rms"] = float(np.sqrt(np.mean(err**2)))
    out["phase_max"] = float(np.max(np.abs(err)))

    # shape: online (at 5 cycles) vs batch of the same 5 cycles, on cycles 3-5
    assert skill5 is not None and rec.stiffness is not None
    sl = slice(0, i5 + 1)
    batch = Skill(n_basis=30).fit(
        rec.t[sl],
        position=rec.position[sl],
        orientation=rec.orientation[sl],
        stiffness=rec.stiffness[sl],
    )
    eval_idx = np.arange(int(np.searchsorted(rec.phase, 3 * TWO_PI)), i5 + 1)
    bphase = batch.demo_phase_[eval_idx]
    ok = np.isfinite(bphase)
    n_grid = 1000
    bcycle = batch.rollout(n_grid, dt=batch.period_ / n_grid)
    ocycle = skill5.rollout(n_grid, dt=skill5.period_ / n_grid)
    for name in CHANNELS:
        data = {
            "position": rec.position,
            "orientation": rec.orientation,
            "stiffness": rec.stiffness,
        }[name][eval_idx]
        b = fit_errors.channel_distance(
            name, data[ok], fit_errors.interpolate_cycle(name, bcycle[name], bphase[ok])
        )
        o = fit_errors.channel_distance(
            name, data, fit_errors.interpolate_cycle(name, ocycle[name], phases[eval_idx])
        )
        out[f"shape_{name}_online"] = float(np.mean(o))
        out[f"shape_{name}_batch"] = float(np.mean(b))
        out[f"shape_{name}_ratio"] = float(np.mean(o) / np.mean(b))

    # update cost after the warm start (pose + SPD(3), 30 basis functions)
    cost = OnlineSkill(period_guess=2.0 * rec.period, n_basis=30)
    i = 0
    while not cost.warm:
        feed(cost, rec, i)
        i += 1
    times, cpu = [], []
    for j in range(i, min(n, i + 2000)):
        c = time.thread_time_ns()
        a = time.perf_counter()
        feed(cost, rec, j)
        times.append(time.perf_counter() - a)
        cpu.append(1e-9 * (time.thread_time_ns() - c))
    out["update_median_us"] = 1e6 * statistics.median(times)
    out["update_p90_us"] = 1e6 * float(np.percentile(times, 90))
    out["update_cpu_median_us"] = 1e6 * statistics.median(cpu)
    # the machine's speed right now: one small numpy operation (a 3-vector sum)
    a3, b3 = np.ones(3), np.ones(3)
    tiny = []
    for _ in range(2000):
        c = time.perf_counter()
        np.add(a3, b3)
        tiny.append(time.perf_counter() - c)
    out["numpy_op_us"] = 1e6 * statistics.median(tiny)

    # hand-over: the skill on the learned cycle at the current phase, the hand's offset from
    # the cycle decaying (``hand_over``), against the older start at the hand (``start_state``)
    # (at the last sample fed: the learner's phase is that sample's)
    i_h, lrn = n - 1, learner
    skill = lrn.to_skill()
    hand = {
        "position": rec.position[i_h],
        "orientation": rec.orientation[i_h],
        "stiffness": rec.stiffness[i_h],
    }
    dt = 0.002
    # the learned cycle's steps: the skill's rollout over as long as the hand-over runs
    roll = skill.rollout(int(round(3 * skill.period_ / dt)) + 1, dt=dt)
    largest = {
        name: float(np.max(dmp.manifold.dist(roll[name][1:], roll[name][:-1])))
        for name, dmp in skill.channels_.items()
    }
    ho = lrn.hand_over(skill, **hand)
    prev = ho.values
    out["handover_start_m"] = float(np.linalg.norm(prev["position"] - rec.position[i_h]))
    out["handover_start_rad"] = float(
        fit_errors.rotation_angle(prev["orientation"], rec.orientation[i_h])
    )
    worst = dict.fromkeys(CHANNELS, 0.0)
    for k in range(int(round(2 * skill.period_ / dt))):
        ho.step(dt)
        cur = ho.values
        for name in CHANNELS:
            d = float(skill.channels_[name].manifold.dist(prev[name], cur[name])) / largest[name]
            if k == 0:
                out[f"handover_first_{name}"] = d
            worst[name] = max(worst[name], d)
        prev = cur
    for name in CHANNELS:
        out[f"handover_worst_{name}"] = worst[name]
    out["handover_decay_periods"] = ho.duration / skill.period_
    state = lrn.start_state(skill, **hand)
    first = skill.step(state, dt)
    for name in CHANNELS:
        m = skill.channels_[name].manifold
        d = float(m.dist(state.channels[name].y, first.channels[name].y)) / largest[name]
        out[f"start_state_first_{name}"] = d
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--sim-seeds", type=int, default=1, help="seeds of the --sim rows")
    parser.add_argument("--sim", action="store_true", help="add the simulated drill hand-over")
    args = parser.parse_args(argv)
    rows = [run_seed(s) for s in range(args.seeds)]
    worst = {k: max(r[k] for r in rows) for k in rows[0]}
    print(f"OnlineSkill, worst of {args.seeds} seeds (realistic recordings, 10 % wavering rate)")
    print(f"{'figure':<52} {'value':>12} {'target':>12}")

    def row(label: str, value: float, target: str, fmt: str = ".4g") -> None:
        print(f"{label:<52} {value:>12{fmt}} {target:>12}")

    row("period after 3 cycles: 2pi/omega vs true instantaneous", worst["period_3_inst"], "< 0.03")
    row("  vs the recording's mean period", worst["period_3_mean"], "")
    row("  last cycle's duration vs the true last cycle's", worst["period_3_cycle"], "")
    row("phase error after 5 cycles, RMS (rad)", worst["phase_rms"], "< 0.1")
    row("phase error after 5 cycles, max (rad)", worst["phase_max"], "")
    for name in CHANNELS:
        row(f"shape {name}: online / batch", worst[f"shape_{name}_ratio"], "<= 1.5")
        row("  online mean", worst[f"shape_{name}_online"], "")
        row("  batch mean", worst[f"shape_{name}_batch"], "")
    row("update, pose + SPD(3), N = 30, median (us)", worst["update_median_us"], "< 100", ".1f")
    row("update, 90th percentile (us)", worst["update_p90_us"], "", ".1f")
    row("update, median CPU time of the thread (us)", worst["update_cpu_median_us"], "", ".1f")
    row("  (one 3-vector np.add on this machine now, us)", worst["numpy_op_us"], "", ".2f")
    row("hand-over: hand to first reference (m)", worst["handover_start_m"], "0")
    row("hand-over: hand to first reference (rad)", worst["handover_start_rad"], "0")
    for name in CHANNELS:
        row(
            f"hand-over: first step / max cycle step, {name}",
            worst[f"handover_first_{name}"],
            "<= 1",
        )
        row(
            "  largest step over 2 periods / max cycle step",
            worst[f"handover_worst_{name}"],
            "<= 1",
        )
        row(
            "  start_state (attractor from the hand): first step",
            worst[f"start_state_first_{name}"],
            "",
        )
    row("hand-over: offset decay time (periods)", worst["handover_decay_periods"], "")
    wheelchair_rows()
    if args.sim:
        sim_rows(args.sim_seeds)
    return 0


def wheelchair_hand(side: str) -> dict[str, Any]:
    """The online learner fed one hand of the recorded wheelchair propulsion (70 Hz, frames
    with a marker missing left out: the learner sees a gap) and its period at every cycle's end,
    against the strokes counted without the library (the peaks of the hand's main coordinate)."""
    from tests import wheelchair

    hand = wheelchair.hand(side)
    strokes = wheelchair.strokes(hand.t, hand.position)
    intervals = np.diff(strokes)
    lrn = OnlineSkill(period_guess=2.0)
    cycles: list[dict[str, float]] = []
    last = 0
    for i, t in enumerate(hand.t):
        p, q = hand.position[i], hand.orientation[i]
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            continue
        st = lrn.update(float(t), position=p, orientation=q)
        if st.warm and st.cycles != last:
            last = st.cycles
            before = intervals[strokes[1:] <= t][-2:]
            cycles.append(
                {
                    "cycles": float(st.cycles),
                    "t": float(t),
                    "skill": lrn.skill_period(),
                    "omega": st.period,
                    "local": float(np.mean(before)) if len(before) else math.nan,
                }
            )
    return {
        "median": float(np.median(intervals)),
        "intervals": intervals,
        "cycles": cycles,
        "gaps": len(hand.missing_runs),
    }


def wheelchair_rows() -> None:
    """The online period on each hand of the wheelchair recording: after 5 cycles against the
    median stroke and against the last two strokes, and over the whole recording."""
    from tests import wheelchair

    if not wheelchair.PATH.is_file():
        print(f"\nwheelchair rows skipped: no {wheelchair.PATH} (set RPDMP_SHARED_DATA)")
        return
    print()
    print("Recorded wheelchair propulsion (70 Hz), the online learner on each hand's pose")
    print(f"{'figure':<52} {'right':>10} {'left':>10} {'target':>12}")
    hands = {side: wheelchair_hand(side) for side in ("R", "L")}

    def line(label: str, values: list[float], target: str = "", fmt: str = ".3f") -> None:
        print(f"{label:<52} {' '.join(f'{format(v, fmt):>10}' for v in values)} {target:>12}")

    def at5(h: dict[str, Any]) -> dict[str, float]:
        return next(c for c in h["cycles"] if c["cycles"] >= 5)

    sides = [hands["R"], hands["L"]]
    line("median stroke (s)", [h["median"] for h in sides])
    line("  strokes' own range, shortest (s)", [float(np.min(h["intervals"])) for h in sides])
    line("  longest (s)", [float(np.max(h["intervals"])) for h in sides])
    line("online period after 5 cycles (s)", [at5(h)["skill"] for h in sides])
    line("  vs the median stroke", [at5(h)["skill"] / h["median"] - 1 for h in sides], "", "+.3f")
    local = [at5(h)["skill"] / at5(h)["local"] - 1 for h in sides]
    line("  vs the last two strokes before it", local, "|.| < 0.03", "+.3f")
    line(
        "  oscillator's 2 pi / omega vs the last two",
        [at5(h)["omega"] / at5(h)["local"] - 1 for h in sides],
        "",
        "+.3f",
    )

    def rms(h: dict[str, Any], key: str) -> float:
        r = [c[key] / c["local"] - 1 for c in h["cycles"] if math.isfinite(c["local"])]
        return float(np.sqrt(np.mean(np.square(r))))

    whole = [rms(h, "skill") for h in sides]
    line("every cycle: online period vs last two strokes, RMS", whole, "< 0.03")
    line("  oscillator's 2 pi / omega, RMS", [rms(h, "omega") for h in sides])
    line(
        "online period's range over the cycles, shortest (s)",
        [min(c["skill"] for c in h["cycles"]) for h in sides],
    )
    line("  longest (s)", [max(c["skill"] for c in h["cycles"]) for h in sides])
    line("marker gaps (frames left out)", [float(h["gaps"]) for h in sides], "", ".0f")
    ok = all(abs(v) < 0.03 for v in local) and all(v < 0.03 for v in whole)
    print(f"online period on the wheelchair hands: {'PASS' if ok else 'FAIL'}")


def sim_rows(seeds: int) -> None:
    """The simulated drill: a scripted person drags 4 turns, hands over, the robot turns 5;
    the saw: 4 strokes, then 5 robot strokes, with either hand-over stiffness."""
    from app.sim.online import run_scripted_handover

    reports = []
    for seed in range(seeds):
        start = time.perf_counter()
        rep = run_scripted_handover("drill", 4, 5, seed=seed)["report"]
        rep["wall_s"] = time.perf_counter() - start
        reports.append(rep)
    print()
    print(f"Simulated drill hand-over after 4 turns, worst of {seeds} seeds")
    print(f"{'figure':<52} {'value':>12} {'target':>12}")

    def line(label: str, value: str, target: str = "") -> None:
        print(f"{label:<52} {value:>12} {target:>12}")

    line("turns taught before the hand-over", f"{max(r['taught_cycles'] for r in reports):.2f}")
    line("turns the robot did", f"{min(r['robot_cycles'] for r in reports):.2f}", ">= 5")
    dev = max(r["deviation_max_m"] for r in reports) * 1000
    line("max distance from the last demonstrated cycle (mm)", f"{dev:.2f}", "< 10")
    mean = max(r["deviation_mean_m"] for r in reports) * 1000
    line("mean distance (mm)", f"{mean:.2f}")
    start_mm = max(r["handover_start_m"] for r in reports) * 1000
    line("first reference to the hand at the hand-over (mm)", f"{start_mm:.3f}")
    taken = all(r["handovers"][-1]["end_s"] for r in reports)
    after = min(r["learner_samples_after_takeback"] for r in reports)
    line("taken back; learner samples after it", f"{taken} {after}")
    line("wall time per run (s)", f"{max(r['wall_s'] for r in reports):.0f}")

    print()
    print(
        f"Simulated saw hand-over after 4 strokes, 6 robot periods, worst of {seeds} seeds; "
        "k_u: the robot's stiffness along the saw (N/m)"
    )
    print(f"{'figure':<52} {'table':>10} {'learned':>10} {'taught':>10} {'target':>18}")
    modes = ("table", "learned", "taught")
    runs: dict[str, list[dict[str, Any]]] = {
        mode: [
            run_scripted_handover("saw", 4, 6, seed=seed, stiffness=mode)["report"]
            for seed in range(seeds)
        ]
        for mode in modes
    }

    def worst(mode: str, key: str, fn: Any = max) -> float:
        return float(fn(r["saw"][key] for r in runs[mode]))

    def saw_row(label: str, values: dict[str, float], target: str = "", fmt: str = ".3f") -> None:
        cells = " ".join(f"{format(values[m], fmt):>10}" for m in modes)
        print(f"{label:<52} {cells} {target:>18}")

    def ratio(mode: str, key: str, fn: Any) -> float:
        return float(fn(r["saw"][f"robot_{key}"] / r["saw"][f"taught_{key}"] for r in runs[mode]))

    def dev(key: str) -> dict[str, float]:
        return {m: max(r[key] for r in runs[m]) * 1000 for m in modes}

    verdicts = []
    strokes = {m: worst(m, "robot_strokes", min) for m in modes}
    saw_row("whole strokes after the hand-over (of 6 periods)", strokes, ">= 5 (table)", ".0f")
    verdicts.append(strokes["table"] >= 5)
    taught = {m: worst(m, "taught_period_s", min) for m in modes}
    saw_row("  taught stroke period, shortest (s)", taught, "")
    per = {m: max(abs(ratio(m, "period_s", f) - 1.0) for f in (min, max)) for m in modes}
    saw_row("robot / taught stroke period, |ratio - 1|", per, "< 0.05 (table)")
    verdicts.append(per["table"] < 0.05)
    amp = {m: ratio(m, "amplitude_m", min) for m in modes}
    saw_row("robot / taught stroke amplitude, smallest", amp, ">= 1 (table)")
    verdicts.append(amp["table"] >= 1.0)
    saw_row("  largest robot / taught amplitude", {m: ratio(m, "amplitude_m", max) for m in modes})
    travel = {m: worst(m, "travel_max_m") for m in modes}
    saw_row("largest travel from the grip (m; the guide: 0.4)", travel, "< 0.4")
    verdicts.append(travel["table"] < 0.4)
    soft = {m: worst(m, "k_toward_partner") for m in modes}
    stiff = {m: worst(m, "k_toward_robot", min) for m in modes}
    saw_row("k_u while the saw goes toward the partner, mean", soft, "table: 100", ".0f")
    saw_row("k_u while it comes back toward the robot, mean", stiff, "up to 1500", ".0f")
    saw_row(
        "  toward partner / toward robot, largest",
        {
            m: max(r["saw"]["k_toward_partner"] / r["saw"]["k_toward_robot"] for r in runs[m])
            for m in modes
        },
        "< 0.3 (table)",
    )
    verdicts.append(soft["table"] < 0.3 * stiff["table"])
    pull = {m: worst(m, "k_partner_pulling") for m in modes}
    saw_row("k_u while the partner pulls, mean", pull, "", ".0f")
    saw_row(
        "k_u while it does not, mean",
        {m: worst(m, "k_partner_not_pulling", min) for m in modes},
        "",
        ".0f",
    )
    saw_row("distance from the last taught stroke, mean (mm)", dev("deviation_mean_m"), "", ".1f")
    saw_row("  max (mm)", dev("deviation_max_m"), "", ".1f")
    print(f"saw hand-over with the table's stiffness: {'PASS' if all(verdicts) else 'FAIL'}")


if __name__ == "__main__":
    raise SystemExit(main())
