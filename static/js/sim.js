// The simulation panel: replay a model, record a scripted demonstration, teach by hand (the
// session's live status from /api/sim/state), and the one-step fit after saving.

import { $, busy, h, say } from "./dom.js";
import { api, guarded } from "./http.js";
import { reportView, valueText, withUnit, wordsFor } from "./metrics.js";
import { emit } from "./state.js";

const POLL_MS = 500;
// while no session is shown: how often the page looks for one started elsewhere (the 3D
// view's panel, the CLI, another page)
const IDLE_POLL_MS = 2000;
/** Snapshot fields too large or too raw to list (the 3D view shows them). */
const HIDDEN = new Set(["mode", "status", "joint_positions", "ee_orientation", "ee_position",
  "stiffness", "scene_geometry", "grip_force", "hand_target", "drag_target", "last", "message",
  "guide", "blocked", "session_id", "name", "touched", "paused", "idle_s", "progress",
  "period_note", "reach_box", "min_fit_cycles", "time_limit_s", "turn_direction", "online"]);
/** Fields that say why the arm cannot follow or what went wrong: shown as warnings. */
const ALERTS = /(^|_)(warning|warnings|reason|why|cannot_follow|follow_problem|limit_reason)$/;

/** The snapshot's fields as [label, text] rows and its alerts, nested objects one level deep. */
export function teachFields(snap) {
  const rows = [];
  const alerts = [];
  // why the arm cannot follow: [{kind, message}] (joint limit, grip, reach)
  const blocked = snap && Array.isArray(snap.blocked) ? snap.blocked : [];
  for (const b of blocked) {
    const text = b && typeof b === "object" ? b.message || b.kind : b;
    if (text) alerts.push(String(text));
  }
  const add = (key, value, prefix) => {
    if (value === null || value === undefined || value === "") return;
    if (ALERTS.test(key)) {
      for (const v of Array.isArray(value) ? value : [value]) if (v) alerts.push(String(v));
      return;
    }
    if (Array.isArray(value) && (value.length > 6 || typeof value[0] === "object")) return;
    const [label, unit] = wordsFor(key === "time" ? "time_s" : key);
    rows.push([prefix ? `${prefix}: ${label.toLowerCase()}` : label, valueText(value, unit), key]);
  };
  for (const [key, value] of Object.entries(snap || {})) {
    if (HIDDEN.has(key)) continue;
    if (value && typeof value === "object" && !Array.isArray(value)) {
      // the session's own figures need no prefix; the scene's and others' are named
      const prefix = { scene_state: "Scene", teach: "", session: "" }[key] ?? wordsFor(key)[0];
      for (const [k, v] of Object.entries(value)) {
        if (!(v && typeof v === "object" && !Array.isArray(v))) add(k, v, prefix);
      }
    } else {
      add(key, value, "");
    }
  }
  if (snap && typeof snap.hand_error_m === "number" && !rows.some((r) => r[2] === "hand_error_m")) {
    rows.push(["Hand to target", valueText(snap.hand_error_m, "m"), "hand_error_m"]);
  }
  return { rows, alerts };
}

/** The online learner in words, and the hand-over (or take-back) button. */
function onlineView(online) {
  const over = Boolean(online.handed_over);
  const act = (path) => guarded("teach-error", () => api("POST", path, {}))
    .then((snap) => snap && renderTeachState(snap));
  return h("p", { class: "online", id: "teach-online" },
    h("strong", {}, "Learned online: "), String(online.summary || "–"), " ",
    h("button", {
      type: "button",
      id: "teach-handover",
      class: "secondary",
      disabled: !over && !online.handover_ready,
      title: over ? "give the arm back to the hand (dragging does the same)"
        : String(online.handover_note || ""),
      onclick: () => act(over ? "/api/teach/takeback" : "/api/teach/handover"),
    }, over ? "Take back" : "Hand over"));
}

function renderTeachState(snap) {
  const { rows, alerts } = teachFields(snap);
  const box = $("teach-live");
  box.replaceChildren(...[
    h("p", { class: "teach-status" }, h("strong", {}, "Status: "), snap.status || snap.mode || "–",
      snap.message ? ` — ${snap.message}` : ""),
    // how far the person got, in plain words (only the person's own drags count)
    snap.progress ? h("p", { class: "progress", "aria-live": "polite" }, String(snap.progress))
      : null,
    snap.online ? onlineView(snap.online) : null,
    snap.guide ? h("p", { class: "hint guide" }, String(snap.guide)) : null,
    alerts.length ? h("ul", { class: "warnings", role: "alert" }, alerts.map((a) => h("li", {}, a)))
      : null,
    h("dl", { class: "facts report" },
      rows.map(([label, text, key]) => [h("dt", {}, label), h("dd", { "data-key": key }, text)])),
  ].filter(Boolean));
}

const teach = { polling: false, timer: null, lastBefore: null, sessionId: null };

/** The session's name and scene as the server holds them (typed here or in the 3D view). */
function showSession(snap) {
  if (!snap || snap.mode !== "teach") return;
  teach.sessionId = snap.session_id || teach.sessionId;
  const input = $("teach-name");
  if (document.activeElement !== input && typeof snap.name === "string") input.value = snap.name;
  else if (document.activeElement !== input && snap.name === null) input.value = "";
  const scene = $("teach-scene");
  if (snap.scene && [...scene.options].some((o) => o.value === snap.scene)) scene.value = snap.scene;
}

/** The name typed here is the session's: every client's stop saves under it. */
async function renameSession() {
  if (!teach.polling) return;
  const name = $("teach-name").value.trim();
  await guarded("teach-error", () => api("POST", "/api/teach/name", { name: name || null }));
}

/** After a reload: a session the server runs is shown, with its Stop button. */
async function resumeTeaching() {
  let snap;
  try {
    const health = await api("GET", "/api/health");
    if (!health || health.simulation !== "running") return;
    snap = await api("GET", "/api/sim/state");
  } catch {
    return;
  }
  if (!snap || snap.mode !== "teach" || teach.polling) return;
  teach.lastBefore = snap.last ? snap.last.id || snap.last.demo_id : null;
  showSession(snap);
  say("teach-status", "A teaching session is running: drag the hand's gizmo in the 3D view.");
  setTeaching(true);
  renderTeachState(snap);
  teach.polling = true;
  teach.timer = setTimeout(pollTeach, POLL_MS);
}

async function pollTeach() {
  teach.timer = null;
  let snap;
  try {
    snap = await api("GET", "/api/sim/state");
  } catch (err) {
    say("teach-error", err.detail || String(err));
    teach.polling = false;
    setTeaching(false);
    return;
  }
  renderTeachState(snap);
  if (snap.mode === "teach") {
    showSession(snap);
    if (teach.polling) teach.timer = setTimeout(pollTeach, POLL_MS);
    return;
  }
  // the session ended without "Stop and save" (a time limit, an error): say so
  teach.polling = false;
  setTeaching(false);
  const lastId = snap.last && (snap.last.id || snap.last.demo_id);
  const saved = lastId && lastId !== teach.lastBefore ? lastId : null;
  const why = snap.message || snap.status || "stopped";
  say("teach-status", saved
    ? `The session ended (${why}); the recording was saved as "${snap.last.name || saved}".`
    : `The session ended: ${why}.`);
  if (saved) {
    offerFit(snap.last.id ? snap.last : snap.last.demo || snap.last);
    await emit("demos");
  }
}

function setTeaching(on) {
  $("teach-start").disabled = on;
  $("teach-stop").disabled = !on;
  $("teach-scripted").disabled = on;
}

/** After a recording is saved: one button fits it, compares and offers the replay. */
function offerFit(demo) {
  const name = demo.name || demo.id;
  $("teach-next").replaceChildren(h("button", {
    type: "button",
    "aria-label": `Fit ${name} and compare`,
    onclick: () => emit("fit-and-compare", demo),
  }, "Fit and compare"));
}

async function startTeaching() {
  say("teach-status", "Starting…");
  $("teach-next").replaceChildren();
  // what the simulation saved last, so an automatic save at the end is told apart
  try {
    const before = await api("GET", "/api/sim/state");
    teach.lastBefore = before && before.last ? before.last.id || before.last.demo_id : null;
  } catch {
    teach.lastBefore = null;
  }
  const name = $("teach-name").value.trim();
  const snap = await guarded("teach-error", () =>
    api("POST", "/api/teach/start", name ? { scene: $("teach-scene").value, name }
      : { scene: $("teach-scene").value }));
  if (snap === undefined) {
    say("teach-status", "");
    return;
  }
  say("teach-status", "Teaching: drag the hand's gizmo in the 3D view.");
  setTeaching(true);
  renderTeachState(snap);
  teach.polling = true;
  teach.timer = setTimeout(pollTeach, POLL_MS);
}

async function stopTeaching() {
  if ($("teach-stop").disabled) return;
  $("teach-stop").disabled = true;
  teach.polling = false;
  if (teach.timer) clearTimeout(teach.timer);
  say("teach-status", "Stopping and saving the recording…");
  const name = $("teach-name").value.trim();
  const demo = await guarded("teach-error", () =>
    api("POST", "/api/teach/stop", name ? { name } : {}));
  if (demo === undefined) {
    // refused (a recording too short to keep, say): the session may go on
    let snap = null;
    try {
      snap = await api("GET", "/api/sim/state");
    } catch {
      snap = null;
    }
    const goesOn = Boolean(snap && snap.mode === "teach");
    setTeaching(goesOn);
    say("teach-status", goesOn ? "Still teaching: the recording was not saved." : "");
    if (goesOn) {
      renderTeachState(snap);
      teach.polling = true;
      teach.timer = setTimeout(pollTeach, POLL_MS);
    }
    return;
  }
  setTeaching(false);
  $("teach-live").replaceChildren();
  const saved = demo.demo || demo;
  say("teach-status", `Saved "${saved.name || saved.id}": ${saved.n_samples ?? "?"} samples` +
    (typeof saved.duration_s === "number" ? `, ${saved.duration_s.toFixed(1)} s` : "") +
    (typeof saved.period_s === "number" ? `, period ${saved.period_s.toFixed(2)} s.` : ", no period found."));
  if (saved.message) $("teach-live").append(h("p", { class: "hint" }, String(saved.message)));
  if (saved.id) offerFit(saved);
  if (saved.id && demo.online_model && demo.online_model.id) offerOnlineCompare(saved, demo.online_model);
  await emit("models");
  await emit("demos");
}

/** Rollouts of both models over the whole recording, from the same request. */
async function rolloutErrors(model, periods) {
  return api("POST", `/api/models/${encodeURIComponent(model.id)}/rollout`, { periods });
}

/**
 * The online skill against the one fitted offline from the same recording: one button fits
 * the recording, rolls both out over it and shows their period and errors side by side.
 */
function offerOnlineCompare(demo, online) {
  const box = h("div", { id: "teach-compare", class: "online-compare" });
  const run = async () => {
    const body = { demo_id: demo.id };
    if (demo.name) body.name = `${demo.name} (offline)`;
    const offline = await guarded("teach-error", () => api("POST", "/api/models", body));
    if (offline === undefined) return;
    await emit("models");
    const period = Number(online.period_s) || Number(offline.period_s) || 1;
    const periods = Math.min(200, Math.max(1, Math.ceil((Number(demo.duration_s) || period) / period) + 1));
    const rolls = await guarded("teach-error", () =>
      Promise.all([rolloutErrors(online, periods), rolloutErrors(offline, periods)]));
    if (rolls === undefined) return;
    box.replaceChildren(onlineCompareTable([online, offline], rolls));
  };
  box.append(
    h("p", {}, h("strong", {}, "Learned online: "), `"${online.name || online.id}"`,
      typeof online.period_s === "number" ? `, period ${online.period_s.toFixed(2)} s` : "",
      " (saved with the recording)."),
    h("button", {
      type: "button",
      id: "teach-compare-run",
      onclick: (ev) => busy(ev.currentTarget, run),
    }, "Fit offline and compare with the online skill"));
  $("teach-next").append(box);
}

/** Two models side by side: a link to each, its period, its errors against the recording. */
export function onlineCompareTable(models, rolls) {
  const names = [];
  for (const r of rolls) for (const c of Object.keys((r && r.errors) || {})) if (!names.includes(c)) names.push(c);
  const cell = (v, unit) => h("td", {}, typeof v === "number" ? withUnit(v, unit) : "–");
  const link = (m) => h("a", { href: `/api/models/${encodeURIComponent(m.id)}`, download: `${m.id}.json` },
    m.name || m.id);
  return h("table", { class: "compare", id: "teach-compare-table" },
    h("caption", {}, "The online skill and the offline fit of the same recording: each rolled "
      + "out from its phase 0 over the recording and compared with it (mean distance, after the "
      + "best phase shift for the online skill)"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, ""),
      h("th", { scope: "col" }, "Online"), h("th", { scope: "col" }, "Offline"))),
    h("tbody", {},
      h("tr", {}, h("th", { scope: "row" }, "Model"), models.map((m) => h("td", {}, link(m)))),
      h("tr", { "data-key": "period_s" }, h("th", { scope: "row" }, "Period"),
        rolls.map((r, i) => cell(r && typeof r.period_s === "number" ? r.period_s : models[i].period_s, "s"))),
      names.map((c) => h("tr", { "data-key": c }, h("th", { scope: "row" }, `${wordsFor(c)[0]} error`),
        rolls.map((r) => {
          const e = r && r.errors && r.errors[c];
          return cell(e ? e.mean : null, e ? e.unit : "");
        }))),
      h("tr", {}, h("th", { scope: "row" }, ""), models.map((m) => h("td", {},
        h("button", { type: "button", class: "secondary", onclick: () => emit("compare", m) },
          "Roll out and plot")))),
    ));
}

async function replay(ev) {
  if (ev) ev.preventDefault();
  $("replay-result").replaceChildren();
  const modelId = $("replay-model").value;
  if (!modelId) {
    say("replay-error", "Fit a model first.");
    return;
  }
  say("replay-status", "Replaying…");
  const body = {
    model_id: modelId,
    scene: $("replay-scene").value,
    periods: Number($("replay-periods").value),
  };
  const out = await busy($("replay-submit"), () =>
    guarded("replay-error", () => api("POST", "/api/sim/replay", body)));
  if (out === undefined) {
    say("replay-status", "");
    return;
  }
  say("replay-status", out.demo
    ? `The executed run is stored as the demonstration "${out.demo.name || out.demo_id}".`
    : "No executed run was stored.");
  $("replay-result").append(reportView(out.report || {}));
  await emit("demos");
}

/** Replay `model` in `scene` (from a fit's result): fill the form, run it. */
export async function replayModel(model, scene) {
  $("replay-model").value = model.id;
  if (scene) $("replay-scene").value = scene;
  $("sim").scrollIntoView({ block: "start" });
  await replay();
}

export function setupSim() {
  $("replay-form").addEventListener("submit", replay);
  $("teach-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    await busy($("teach-scripted"), async () => {
      $("teach-start").disabled = true;
      say("teach-status", "Recording…");
      $("teach-next").replaceChildren();
      const body = { scene: $("teach-scene").value, periods: Number($("teach-periods").value) };
      const demo = await guarded("teach-error", () => api("POST", "/api/teach/scripted", body));
      $("teach-start").disabled = false;
      if (demo === undefined) {
        say("teach-status", "");
        return;
      }
      say("teach-status", `Recorded "${demo.name || demo.id}".`);
      offerFit(demo);
      await emit("demos");
    });
  });
  $("teach-start").addEventListener("click", () => busy($("teach-start"), startTeaching)
    .then(() => setTeaching(teach.polling)));
  $("teach-stop").addEventListener("click", stopTeaching);
  $("teach-name").addEventListener("change", renameSession);
  resumeTeaching();
  // a session started elsewhere is shown here too, with its Stop button
  setInterval(() => {
    if (!teach.polling && !document.hidden && !$("teach-start").disabled) resumeTeaching();
  }, IDLE_POLL_MS);
}
