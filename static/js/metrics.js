// How errors and reports are shown: every error says what it measures, every figure has its
// unit, every report key is said in words.

import { h, fmt } from "./dom.js";

/** The errors a fit reports, by name, with what each measures. */
export const ERROR_KINDS = [
  {
    key: "shape",
    title: "Shape error",
    what: "each recorded sample against the model at the phase the fit assigned it " +
      "(a wavering rate does not count)",
  },
  {
    key: "timing",
    title: "Timing error",
    what: "the model run forward in time from the start of the kept span, against the " +
      "recording (the rate's wobble counts)",
  },
  {
    key: "spread",
    title: "Cycle-to-cycle spread",
    what: "the recording's own variation from one cycle to the next: the floor a model can reach",
  },
];

/** What the older summaries' single `errors` measure. */
const LEGACY_FIT = {
  key: "errors",
  title: "Fit error",
  what: "the learned cycle against every sample of the cycles used, each compared at the " +
    "phase the fit assigned it",
};

/** What a rollout's `errors` measure (time-aligned, so a wavering rate counts). */
export const ROLLOUT_ERRORS = {
  key: "errors",
  title: "Rollout error",
  what: "the rollout run forward in time from phase 0, against each recorded sample at the " +
    "same time (the rate's wobble counts)",
};

/** {channel: {mean, max, unit}} from a metrics block (bare, or under `errors`). */
function channels(block) {
  if (!block || typeof block !== "object") return null;
  const inner = block.errors && typeof block.errors === "object" ? block.errors : block;
  const out = {};
  for (const [name, e] of Object.entries(inner)) {
    if (e && typeof e === "object" && typeof e.mean === "number") out[name] = e;
  }
  return Object.keys(out).length ? out : null;
}

/** The error kinds present in `metrics` (shape, timing, spread; else the legacy `errors`). */
export function errorKinds(metrics, legacy = LEGACY_FIT) {
  const m = metrics || {};
  const kinds = ERROR_KINDS.map((k) => ({ ...k, errors: channels(m[k.key]) }))
    .filter((k) => k.errors);
  if (kinds.length || !legacy) return kinds;
  const old = channels(m.errors);
  return old ? [{ ...legacy, errors: old }] : [];
}

/** Display a value with its unit: metres as mm below 1 m, radians with degrees. */
export function withUnit(value, unit) {
  if (typeof value !== "number") return fmt(value);
  if (unit === "m" && Math.abs(value) < 1) return `${fmt(value * 1000)} mm`;
  if (unit === "rad") return `${fmt(value)} rad (${fmt((value * 180) / Math.PI)}°)`;
  return `${fmt(value)} ${unit}`;
}

/**
 * A table: one row per channel, mean and max of each error kind, and below it what each
 * kind measures.
 */
export function errorsTable(kinds, caption) {
  const names = [];
  for (const k of kinds) for (const c of Object.keys(k.errors)) if (!names.includes(c)) names.push(c);
  const head = h("tr", {}, h("th", { scope: "col" }, "Channel"),
    kinds.map((k) => [
      h("th", { scope: "col", title: k.what }, `${k.title}: mean`),
      h("th", { scope: "col", title: k.what }, `${k.title}: max`),
    ]));
  const rows = names.map((c) => h("tr", { "data-channel": c },
    h("th", { scope: "row" }, c),
    kinds.map((k) => {
      const e = k.errors[c];
      return e
        ? [h("td", { class: "num", "data-kind": k.key, "data-stat": "mean", "data-value": e.mean },
          withUnit(e.mean, e.unit)),
        h("td", { class: "num", "data-kind": k.key, "data-stat": "max", "data-value": e.max },
          withUnit(e.max, e.unit))]
        : [h("td", {}, "–"), h("td", {}, "–")];
    })));
  return h("div", { class: "errors-block" },
    h("table", { class: "errors" },
      h("caption", {}, caption),
      h("thead", {}, head),
      h("tbody", {}, rows)),
    h("dl", { class: "measures" },
      kinds.map((k) => [h("dt", {}, k.title), h("dd", {}, k.what)])));
}

/** The kept span {start_s, end_s, n_cycles} of a summary's metrics (or a rollout), or null. */
export function keptSpan(metrics) {
  const sp = metrics && metrics.span;
  if (sp && typeof sp.start_s === "number" && typeof sp.end_s === "number" && sp.end_s > sp.start_s) {
    return sp;
  }
  return null;
}

/** Warnings a summary carries: its own list, an unverified period, a shape far above spread. */
export function warningsOf(metrics) {
  const m = metrics || {};
  const out = Array.isArray(m.warnings) ? m.warnings.map(String) : [];
  if (m.period_verified === false && !out.some((w) => /verif/i.test(w))) {
    out.push("The period is not verified: the recording holds fewer than two repetitions.");
  }
  return out;
}

/** Facts of a fit: period, cycles, kept span, verification, fit time. */
export function fitFacts(summary) {
  const m = summary.metrics || {};
  const span = keptSpan(m);
  const facts = [
    ["Period", summary.period_s == null ? "–" : `${fmt(summary.period_s)} s`],
    ["Cycles used", fmt(span && span.n_cycles != null ? span.n_cycles : summary.n_cycles)],
  ];
  if (span) facts.push(["Kept span", `${fmt(span.start_s)} s to ${fmt(span.end_s)} s`]);
  if (typeof m.period_verified === "boolean") {
    facts.push(["Period verified by repetition", m.period_verified ? "yes" : "no"]);
  }
  if (typeof m.fit_time_s === "number") facts.push(["Fit time", `${fmt(m.fit_time_s)} s`]);
  return h("dl", { class: "facts" }, facts.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

export function warningsList(warnings) {
  if (!warnings.length) return null;
  return h("ul", { class: "warnings", role: "note" },
    warnings.map((w) => h("li", {}, w)));
}

/** Short text for the models table: the first error kind's means. */
export function meanErrorText(summary) {
  const kinds = errorKinds(summary.metrics);
  if (!kinds.length) return "–";
  const k = kinds[0];
  const parts = Object.entries(k.errors).map(([c, e]) => `${c} ${withUnit(e.mean, e.unit)}`);
  return `${k.title} (mean): ${parts.join("; ")}`;
}

// ------------------------------------------------------------------ replay reports in words

const REPORT_WORDS = {
  n_samples: ["Samples recorded", ""],
  duration_s: ["Duration", "s"],
  grip_held: ["Grip held to the end", ""],
  stiffness_source: ["Stiffness taken from", ""],
  min_stiffness_eigenvalue: ["Smallest stiffness eigenvalue", "N/m"],
  wheel_turns: ["Wheel turns done", "turns"],
  commanded_turns: ["Wheel turns commanded", "turns"],
  all_turns_completed: ["All commanded turns done", ""],
  drill_depth_m: ["Drill depth", "m"],
  stroke_amplitude_m: ["Saw stroke amplitude", "m"],
  strokes_m: ["Saw strokes", "m"],
  period_measured_s: ["Measured period", "s"],
  cycle_periods_s: ["Period of each cycle", "s"],
  max_partner_force_n: ["Largest partner force", "N"],
  all_stiffness_spd: ["Stiffness positive definite throughout", ""],
  steady_from_cycle: ["Steady from cycle", ""],
  dt: ["Time step", "s"],
  periods: ["Periods commanded", ""],
  period_s: ["Period", "s"],
  scene: ["Scene", ""],
  start_residual_m: ["Start offset from the model's first pose", "m"],
  hand_error_m: ["Hand to its target", "m"],
  wheel_angle: ["Wheel angle", "rad"],
  load_torque: ["Load torque", "N m"],
  drill_depth: ["Drill depth", "m"],
  saw_position: ["Saw position on its guide", "m"],
  saw_velocity: ["Saw velocity", "m/s"],
  partner_force: ["Partner's force", "N"],
  partner_phase: ["Partner's phase", "cycles"],
  time_s: ["Simulated time", "s"],
  time_left_s: ["Time left", "s"],
  elapsed_s: ["Time taught", "s"],
  cycles: ["Cycles recognised", ""],
  n_cycles: ["Cycles recognised", ""],
  period_estimate_s: ["Period estimate", "s"],
  enough_cycles: ["Enough cycles to fit", ""],
  following: ["The arm follows the hand", ""],
  reach_box: ["Reach box", ""],
  recorded_s: ["Recorded", "s"],
  period_note: ["Period", ""],
  min_fit_cycles: ["Cycles needed to fit", ""],
  time_limit_s: ["Session limit", "s"],
  asked_turns: ["Turns asked by the drag", "turns"],
  asked_slide_m: ["Slide asked by the drag", "m"],
  ready_to_fit: ["Enough cycles to fit", ""],
};

const TRACKING = /^(mean|max)_(.+?)_(error|force)_([a-z]+)$/;
const SUFFIX_UNITS = [["_n_per_m", "N/m"], ["_m", "m"], ["_s", "s"], ["_rad", "rad"],
  ["_deg", "°"], ["_hz", "Hz"], ["_n", "N"]];

function sentence(key) {
  const text = key.replaceAll("_", " ");
  return text.charAt(0).toUpperCase() + text.slice(1);
}

export function wordsFor(key) {
  if (REPORT_WORDS[key]) return REPORT_WORDS[key];
  for (const [suffix, unit] of SUFFIX_UNITS) {
    if (key.endsWith(suffix)) return [sentence(key.slice(0, -suffix.length)), unit];
  }
  return [sentence(key), ""];
}

export function valueText(value, unit) {
  if (typeof value === "boolean") return value ? "yes" : "no";
  if (Array.isArray(value)) {
    const shown = value.slice(0, 6).map((v) => (unit && unit !== "m" ? `${fmt(v)}` : fmt(v)));
    const more = value.length > 6 ? `, … (${value.length} in all)` : "";
    return `${shown.join(", ")}${more}${unit ? ` ${unit}` : ""}`;
  }
  if (typeof value === "number") return unit ? withUnit(value, unit) : fmt(value);
  return String(value);
}

/** A replay report: its status (with the reason), the tracking errors, the task's figures. */
export function reportView(report) {
  const r = report || {};
  const lines = Array.isArray(r.lines) ? r.lines : null;
  const tracking = new Map();
  const facts = [];
  for (const [key, value] of Object.entries(r)) {
    if (key === "status" || key === "reason") continue;
    const m = TRACKING.exec(key);
    if (m && typeof value === "number") {
      if (m[4] === "deg") continue; // the radians row shows degrees too
      const unit = { m: "m", rad: "rad", n: "N" }[m[4]] || m[4];
      const row = `${sentence(m[2])} ${m[3]}`;
      if (!tracking.has(row)) tracking.set(row, { unit });
      tracking.get(row)[m[1]] = value;
      continue;
    }
    if (lines) continue; // the server's words below
    if (value === null) continue;
    if (typeof value === "object" && !Array.isArray(value)) continue;
    if (Array.isArray(value) && (!value.length || typeof value[0] !== "number")) continue;
    const [label, unit] = wordsFor(key);
    facts.push(h("dt", {}, label), h("dd", { "data-key": key }, valueText(value, unit)));
  }
  const said = new Map((lines || []).map((l) => [l.key, l]));
  for (const line of lines || []) {
    if (["status", "reason", "task"].includes(line.key) || TRACKING.test(line.key)) continue;
    facts.push(h("dt", {}, line.label), h("dd", { "data-key": line.key }, line.text));
  }
  const status = r.status || "unknown";
  const ok = status === "completed";
  const statusText = said.has("status") ? said.get("status").text : status;
  const parts = [
    h("p", { class: ok ? "ok" : "warn", "data-status": status }, h("strong", {}, "Status: "),
      statusText, r.reason ? ` (${r.reason})` : ""),
  ];
  if (said.has("task")) {
    parts.push(h("p", { class: r.task && r.task.completed ? "ok" : "warn", "data-key": "task" },
      h("strong", {}, `${said.get("task").label}: `), said.get("task").text));
  }
  if (tracking.size) {
    parts.push(h("table", { class: "errors" },
      h("caption", {}, "Tracking: the simulated hand against the model's command"),
      h("thead", {}, h("tr", {},
        h("th", { scope: "col" }, "Quantity"),
        h("th", { scope: "col" }, "Mean"),
        h("th", { scope: "col" }, "Max"))),
      h("tbody", {}, [...tracking].map(([name, e]) => h("tr", {},
        h("th", { scope: "row" }, name),
        h("td", { class: "num" }, withUnit(e.mean, e.unit)),
        h("td", { class: "num" }, withUnit(e.max, e.unit)))))));
  }
  parts.push(h("dl", { class: "facts report" }, facts));
  return h("div", { class: "report" }, parts);
}
