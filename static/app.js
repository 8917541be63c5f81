// rpdmp studio: the browser page. Plain ES module, no build step, no external requests.
// Every server value is written with textContent (never innerHTML), so names cannot inject markup.

import { renderRulesTable, readRulesTable, markInvalid } from "./table.js";

const TOKEN_KEY = "rpdmp-token";
const $ = (id) => document.getElementById(id);

// ------------------------------------------------------------------ DOM helpers

/** Create an element: h("td", {class: "num"}, "text", child, ...). */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2), value);
    } else if (value === true) {
      el.setAttribute(key, "");
    } else {
      el.setAttribute(key, String(value));
    }
  }
  for (const child of children.flat()) {
    if (child === undefined || child === null || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

function say(id, text) {
  $(id).textContent = text || "";
}

function fmt(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (typeof x !== "number") return String(x);
  if (x !== 0 && (Math.abs(x) < 1e-3 || Math.abs(x) >= 1e5)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

function fmtDate(iso) {
  if (!iso) return "–";
  return String(iso).replace("T", " ").replace(/\.\d+Z?$/, "").replace(/Z$/, "");
}

// ------------------------------------------------------------------ HTTP

class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
  }
}

function token() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

function authHeaders() {
  const t = token();
  return t ? { Authorization: `Bearer ${t}` } : {};
}

function detailText(body, status) {
  if (body && body.detail !== undefined) {
    return typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail);
  }
  return `HTTP ${status}`;
}

/** fetch with the token; JSON in and out; throws ApiError with the API's detail text. */
async function api(method, path, body) {
  const init = { method, headers: { ...authHeaders() } };
  if (body instanceof FormData) {
    init.body = body;
  } else if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, `cannot reach the server: ${err.message}`);
  }
  let data = null;
  const text = await res.text();
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = text;
    }
  }
  if (res.status === 401) showTokenPanel(detailText(data, res.status));
  if (!res.ok) throw new ApiError(res.status, detailText(data, res.status));
  return data;
}

/** Run an action, showing its error (the API's detail) in the element `errorId`. */
async function guarded(errorId, action) {
  say(errorId, "");
  try {
    return await action();
  } catch (err) {
    say(errorId, err instanceof ApiError ? err.detail : String(err));
    return undefined;
  }
}

// ------------------------------------------------------------------ token

function showTokenPanel(detail) {
  $("token-panel").hidden = false;
  say("token-error", token() ? detail : "");
}

function setupToken() {
  $("token-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const value = $("token-input").value.trim();
    if (!value) return;
    sessionStorage.setItem(TOKEN_KEY, value);
    $("token-input").value = "";
    $("token-panel").hidden = true;
    say("token-error", "");
    loadAll();
  });
}

/** Downloads through a link cannot carry the header: with a token, fetch a blob instead. */
function downloadLink(href, filename, text, label) {
  return h("a", {
    href,
    download: filename,
    class: "button-link",
    "aria-label": label,
    onclick: async (ev) => {
      if (!token()) return;
      ev.preventDefault();
      const res = await fetch(href, { headers: authHeaders() });
      if (!res.ok) return;
      const url = URL.createObjectURL(await res.blob());
      const a = h("a", { href: url, download: filename });
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 1000);
    },
  }, text);
}

// ------------------------------------------------------------------ 3D viewer

const viewer = { enabled: false };

async function loadViewer() {
  say("viewer-error", "");
  try {
    const info = await api("GET", "/api/viewer");
    viewer.enabled = Boolean(info && info.enabled && info.url);
    const frame = $("viewer-frame");
    frame.replaceChildren();
    if (viewer.enabled) {
      say("viewer-status", "");
      frame.append(h("iframe", { src: info.url, title: "3D viewer", class: "viewer" }));
    } else {
      say("viewer-status", "3D viewer not available (disabled on this server)");
    }
  } catch (err) {
    viewer.enabled = false;
    if (err.status === 404) say("viewer-status", "3D viewer not available");
    else {
      say("viewer-status", "3D viewer not available");
      say("viewer-error", err.detail);
    }
  }
}

function showIn3dButton(kind, id, label) {
  if (!viewer.enabled) return null;
  return h("button", {
    type: "button",
    class: "secondary",
    "aria-label": `Show ${label} in 3D`,
    onclick: () =>
      guarded("viewer-error", async () => {
        await api("POST", "/api/viewer/show", { [kind]: id });
        say("viewer-status", `Showing ${label} in the 3D view`);
        $("viewer").scrollIntoView({ block: "nearest" });
      }),
  }, "Show in 3D");
}

// ------------------------------------------------------------------ demonstrations

const state = { demos: [], models: [] };

async function loadDemos() {
  const demos = await guarded("demos-error", () => api("GET", "/api/demos"));
  if (demos === undefined) return;
  state.demos = demos;
  renderDemos();
}

function renderDemos() {
  const body = $("demos-table").tBodies[0];
  body.replaceChildren();
  if (!state.demos.length) {
    body.append(h("tr", {}, h("td", { colspan: 7, class: "empty" }, "No demonstrations yet.")));
    return;
  }
  for (const d of state.demos) {
    const name = d.name || d.id;
    body.append(
      h("tr", { "data-id": d.id },
        h("td", { class: "name" }, name),
        h("td", {}, fmtDate(d.created)),
        h("td", { class: "num" }, `${fmt(d.duration_s)} s`),
        h("td", { class: "num" }, d.n_samples),
        h("td", {}, (d.channels || []).join(", ")),
        h("td", { class: "num period", title: d.period_s == null ? "no period found" : null },
          d.period_s == null ? "–" : `${fmt(d.period_s)} s`),
        h("td", { class: "actions" },
          h("button", { type: "button", onclick: () => openFit(d) , "aria-label": `Fit ${name}` },
            "Fit"),
          downloadLink(`/api/demos/${encodeURIComponent(d.id)}/mcap`, `${d.id}.mcap`, "MCAP",
            `Download the MCAP file of ${name}`),
          showIn3dButton("demo_id", d.id, name),
          h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Delete ${name}`,
            onclick: () => deleteDemo(d),
          }, "Delete"))));
  }
}

async function deleteDemo(d) {
  if (!window.confirm(`Delete the demonstration "${d.name || d.id}"?`)) return;
  await guarded("demos-error", () => api("DELETE", `/api/demos/${encodeURIComponent(d.id)}`));
  if ($("fit-demo-id").value === d.id) $("fit-form").hidden = true;
  await loadDemos();
}

function setupUpload() {
  $("upload-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    say("upload-status", "");
    const file = $("upload-file").files[0];
    if (!file) {
      say("upload-error", "Choose an MCAP file first.");
      return;
    }
    const form = new FormData();
    form.append("file", file);
    const name = $("upload-name").value.trim();
    if (name) form.append("name", name);
    say("upload-status", "Uploading…");
    const demo = await guarded("upload-error", () => api("POST", "/api/demos", form));
    if (demo === undefined) {
      say("upload-status", "");
      return;
    }
    say("upload-status", `Uploaded "${demo.name}" (${demo.n_samples} samples).`);
    $("upload-form").reset();
    await loadDemos();
  });
}

// ------------------------------------------------------------------ fitting

function openFit(d) {
  $("fit-demo-id").value = d.id;
  $("fit-title").textContent = `Fit a model to "${d.name || d.id}"`;
  say("fit-status", "");
  say("fit-error", "");
  $("fit-result").replaceChildren();
  $("fit-form").hidden = false;
  $("fit-n-basis").focus();
}

function fitOptions() {
  const out = {};
  const n = $("fit-n-basis").value.trim();
  if (n !== "") out.n_basis = Number(n);
  const orientation = $("fit-orientation").value;
  if (orientation) out.orientation = orientation;
  const regression = $("fit-regression").value;
  if (regression) out.regression = regression;
  const transport = $("fit-transport").value;
  if (transport) out.transport = transport === "true";
  return out;
}

function errorsTable(errors, caption) {
  const rows = Object.entries(errors || {}).map(([channel, e]) =>
    h("tr", {},
      h("th", { scope: "row" }, channel),
      h("td", { class: "num" }, `${fmt(e.mean)} ${e.unit}`),
      h("td", { class: "num" }, `${fmt(e.max)} ${e.unit}`)));
  return h("table", { class: "errors" },
    h("caption", {}, caption),
    h("thead", {}, h("tr", {},
      h("th", { scope: "col" }, "Channel"),
      h("th", { scope: "col" }, "Mean error"),
      h("th", { scope: "col" }, "Max error"))),
    h("tbody", {}, rows));
}

function setupFit() {
  $("fit-cancel").addEventListener("click", () => {
    $("fit-form").hidden = true;
  });
  $("fit-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    $("fit-result").replaceChildren();
    say("fit-status", "Fitting…");
    $("fit-submit").disabled = true;
    const body = { demo_id: $("fit-demo-id").value, ...fitOptions() };
    const model = await guarded("fit-error", () => api("POST", "/api/models", body));
    $("fit-submit").disabled = false;
    if (model === undefined) {
      say("fit-status", "");
      return;
    }
    say("fit-status", `Fitted model "${model.name}".`);
    const m = model.metrics || {};
    $("fit-result").append(
      h("dl", { class: "facts" },
        h("dt", {}, "Period"), h("dd", {}, `${fmt(model.period_s)} s`),
        h("dt", {}, "Cycles"), h("dd", {}, fmt(model.n_cycles)),
        m.fit_time_s !== undefined ? [h("dt", {}, "Fit time"), h("dd", {}, `${fmt(m.fit_time_s)} s`)]
          : null),
      errorsTable(m.errors, "Reproduction error against the demonstration"));
    await loadModels();
  });
}

// ------------------------------------------------------------------ models

async function loadModels() {
  const models = await guarded("models-error", () => api("GET", "/api/models"));
  if (models === undefined) return;
  state.models = models;
  renderModels();
}

function meanErrorText(m) {
  const errors = (m.metrics && m.metrics.errors) || {};
  const parts = Object.entries(errors).map(([c, e]) => `${c} ${fmt(e.mean)} ${e.unit}`);
  return parts.length ? parts.join("; ") : "–";
}

function renderModels() {
  const body = $("models-table").tBodies[0];
  body.replaceChildren();
  if (!state.models.length) {
    body.append(h("tr", {}, h("td", { colspan: 7, class: "empty" }, "No models yet.")));
  }
  for (const m of state.models) {
    const name = m.name || m.id;
    body.append(
      h("tr", { "data-id": m.id },
        h("td", { class: "name" }, name),
        h("td", {}, fmtDate(m.created)),
        h("td", {}, (m.channels || []).join(", ")),
        h("td", { class: "num" }, m.period_s == null ? "–" : `${fmt(m.period_s)} s`),
        h("td", { class: "num" }, fmt(m.n_cycles)),
        h("td", { class: "errs" }, meanErrorText(m)),
        h("td", { class: "actions" },
          h("button", { type: "button", onclick: () => openRollout(m), "aria-label": `Roll out ${name}` },
            "Rollout"),
          downloadLink(`/api/models/${encodeURIComponent(m.id)}`, `${m.id}.json`, "JSON",
            `Download the model JSON of ${name}`),
          showIn3dButton("model_id", m.id, name),
          h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Delete ${name}`,
            onclick: () => deleteModel(m),
          }, "Delete"))));
  }
  const select = $("replay-model");
  const chosen = select.value;
  select.replaceChildren(
    ...state.models.map((m) => h("option", { value: m.id }, m.name || m.id)));
  if (state.models.some((m) => m.id === chosen)) select.value = chosen;
}

async function deleteModel(m) {
  if (!window.confirm(`Delete the model "${m.name || m.id}"?`)) return;
  await guarded("models-error", () => api("DELETE", `/api/models/${encodeURIComponent(m.id)}`));
  if ($("rollout-model-id").value === m.id) $("rollout-form").hidden = true;
  await loadModels();
}

// ------------------------------------------------------------------ rollout and plot

function openRollout(m) {
  $("rollout-model-id").value = m.id;
  $("rollout-title").textContent = `Roll out "${m.name || m.id}"`;
  say("rollout-status", "");
  say("rollout-error", "");
  $("rollout-result").replaceChildren();
  $("rollout-form").hidden = false;
  $("rollout-periods").focus();
}

const SVG_NS = "http://www.w3.org/2000/svg";

function s(tag, attrs = {}, text) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  if (text !== undefined) el.textContent = text;
  return el;
}

/**
 * The demo's samples of one cycle, on the rollout's time axis. The API compares demo time t
 * with rollout time t + phase_shift_s, so a demo sample at t belongs at phase
 * (t + shift) mod period. One whole cycle is taken (the second when the demo has it).
 */
export function demoCycle(samples, periodS, shiftS) {
  const t0 = samples.t[0];
  const tau = samples.t.map((t) => t - t0 + shiftS);
  const last = tau[tau.length - 1];
  const cycle = last >= 2 * periodS ? 1 : 0;
  const x = [];
  const p = [];
  tau.forEach((v, i) => {
    if (v >= cycle * periodS && v < (cycle + 1) * periodS) {
      x.push(v - cycle * periodS);
      p.push(samples.position[i]);
    }
  });
  return { x, p };
}

/** Small multiples: x, y, z of the demo (dashed) and the rollout (solid) over one period. */
export function positionPlot(demo, roll, periodS) {
  const W = 720;
  const panelH = 90;
  const left = 64;
  const right = 12;
  const top = 24;
  const gap = 18;
  const H = top + 3 * panelH + 2 * gap + 30;
  const svg = s("svg", {
    viewBox: `0 0 ${W} ${H}`,
    width: "100%",
    role: "img",
    class: "plot",
    "aria-label": "Position over one period: demonstration (dashed) and rollout (solid)",
  });
  svg.append(s("title", {}, "Position over one period: demonstration and rollout"));
  const X = (v) => left + (v / periodS) * (W - left - right);
  const axes = ["x", "y", "z"];
  const colors = ["#c0392b", "#1e8449", "#1f5fa8"];
  axes.forEach((name, k) => {
    const y0 = top + k * (panelH + gap);
    const values = [...demo.p.map((r) => r[k]), ...roll.p.map((r) => r[k])];
    let lo = Math.min(...values);
    let hi = Math.max(...values);
    if (!(hi - lo > 1e-9)) {
      lo -= 0.001;
      hi += 0.001;
    }
    const Y = (v) => y0 + panelH - ((v - lo) / (hi - lo)) * panelH;
    svg.append(s("rect", { x: left, y: y0, width: W - left - right, height: panelH,
      class: "panel" }));
    svg.append(s("text", { x: left - 8, y: y0 + 10, "text-anchor": "end", class: "tick" },
      fmt(hi)));
    svg.append(s("text", { x: left - 8, y: y0 + panelH, "text-anchor": "end", class: "tick" },
      fmt(lo)));
    svg.append(s("text", { x: 6, y: y0 + panelH / 2 + 4, class: "axis" }, `${name} (m)`));
    const line = (xs, ps, cls) =>
      s("polyline", {
        points: xs.map((v, i) => `${X(v).toFixed(1)},${Y(ps[i][k]).toFixed(1)}`).join(" "),
        class: cls,
        stroke: colors[k],
      });
    if (demo.x.length) svg.append(line(demo.x, demo.p, "demo"));
    svg.append(line(roll.x, roll.p, "rollout"));
  });
  const yAxis = top + 3 * panelH + 2 * gap;
  svg.append(s("text", { x: left, y: yAxis + 4, class: "tick" }, "0 s"));
  svg.append(s("text", { x: W - right, y: yAxis + 4, "text-anchor": "end", class: "tick" },
    `${fmt(periodS)} s`));
  svg.append(s("text", { x: (left + W) / 2, y: yAxis + 22, "text-anchor": "middle", class: "axis" },
    "time from phase 0 — dashed: demonstration, solid: rollout"));
  return svg;
}

function setupRollout() {
  $("rollout-cancel").addEventListener("click", () => {
    $("rollout-form").hidden = true;
  });
  $("rollout-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const id = $("rollout-model-id").value;
    const out = $("rollout-result");
    out.replaceChildren();
    say("rollout-status", "Rolling out…");
    const periods = Number($("rollout-periods").value);
    const roll = await guarded("rollout-error", () =>
      api("POST", `/api/models/${encodeURIComponent(id)}/rollout`, { periods }));
    if (roll === undefined) {
      say("rollout-status", "");
      return;
    }
    say("rollout-status", `${roll.t.length} samples, ${fmt(roll.periods)} periods of ` +
      `${fmt(roll.period_s)} s.`);
    if (roll.errors) {
      out.append(errorsTable(roll.errors, "Rollout error against the demonstration"));
    } else {
      out.append(h("p", { class: "hint" },
        "No errors: the demonstration is gone or the rollout is shorter than one period."));
    }
    if (!roll.position) return;
    const period = roll.period_s;
    const rollCycle = { x: [], p: [] };
    roll.t.forEach((t, i) => {
      if (t <= period + 1e-9) {
        rollCycle.x.push(t);
        rollCycle.p.push(roll.position[i]);
      }
    });
    let demoPart = { x: [], p: [] };
    if (roll.demo_id) {
      const samples = await guarded("rollout-error", () =>
        api("GET", `/api/demos/${encodeURIComponent(roll.demo_id)}/samples?max_points=4000`));
      if (samples) demoPart = demoCycle(samples, period, roll.phase_shift_s || 0);
    }
    out.append(h("figure", {}, positionPlot(demoPart, rollCycle, period),
      h("figcaption", {}, "Position over one period (dashed: demonstration, solid: rollout)")));
  });
}

// ------------------------------------------------------------------ simulation

const TRACKING = /^(mean|max)_(.+)_error_([a-z]+)$/;
const UNITS = { m: "m", rad: "rad", deg: "°", n: "N" };

function factText(value) {
  if (Array.isArray(value)) {
    const shown = value.slice(0, 6).map((v) => fmt(v)).join(", ");
    return value.length > 6 ? `${shown}, … (${value.length})` : shown;
  }
  if (typeof value === "boolean") return value ? "yes" : "no";
  return fmt(value);
}

/** A replay report: status, the tracking errors as a table, the task's figures as a list. */
export function reportView(report) {
  const tracking = new Map();
  const facts = [];
  for (const [key, value] of Object.entries(report || {})) {
    if (key === "status" || key === "reason") continue;
    const m = TRACKING.exec(key);
    if (m && typeof value === "number") {
      const rowKey = `${m[2]} (${UNITS[m[3]] || m[3]})`;
      if (!tracking.has(rowKey)) tracking.set(rowKey, {});
      tracking.get(rowKey)[m[1]] = value;
      continue;
    }
    if (value !== null && typeof value === "object" && !Array.isArray(value)) continue;
    if (Array.isArray(value) && (!value.length || typeof value[0] !== "number")) continue;
    facts.push(h("dt", {}, key.replaceAll("_", " ")), h("dd", {}, factText(value)));
  }
  const status = report && report.status ? report.status : "unknown";
  const parts = [
    h("p", { class: status === "completed" ? "ok" : "warn" },
      h("strong", {}, "Status: "), status, report && report.reason ? ` (${report.reason})` : ""),
  ];
  if (tracking.size) {
    parts.push(h("table", { class: "errors" },
      h("caption", {}, "Tracking error"),
      h("thead", {}, h("tr", {},
        h("th", { scope: "col" }, "Quantity"),
        h("th", { scope: "col" }, "Mean"),
        h("th", { scope: "col" }, "Max"))),
      h("tbody", {}, [...tracking].map(([name, e]) => h("tr", {},
        h("th", { scope: "row" }, name.replaceAll("_", " ")),
        h("td", { class: "num" }, fmt(e.mean)),
        h("td", { class: "num" }, fmt(e.max)))))));
  }
  parts.push(h("dl", { class: "facts report" }, facts));
  return h("div", { class: "report" }, parts);
}

function setupSim() {
  $("replay-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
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
    const out = await guarded("replay-error", () => api("POST", "/api/sim/replay", body));
    if (out === undefined) {
      say("replay-status", "");
      return;
    }
    const report = out.report || {};
    say("replay-status", out.demo
      ? `The executed run is stored as the demonstration "${out.demo.name || out.demo_id}".`
      : "No executed run was stored.");
    $("replay-result").append(reportView(report));
    await loadDemos();
  });
  $("teach-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    say("teach-status", "Recording…");
    const body = { scene: $("teach-scene").value, periods: Number($("teach-periods").value) };
    const demo = await guarded("teach-error", () => api("POST", "/api/teach/scripted", body));
    if (demo === undefined) {
      say("teach-status", "");
      return;
    }
    say("teach-status", `Recorded "${demo.name || demo.id}".`);
    await loadDemos();
  });
}

// ------------------------------------------------------------------ collaboration table

const collab = { table: null, defaults: null };

async function loadTable() {
  const table = await guarded("collab-error", () => api("GET", "/api/collaboration/table"));
  if (table === undefined) return;
  collab.table = table;
  renderRulesTable(table);
  say("collab-status", "");
}

/** The library's JSON Schema carries every field's default: the reset button uses it. */
async function loadTableDefaults() {
  try {
    const schema = await api("GET", "/api/schemas/collaboration_table");
    const props = (schema && schema.properties) || {};
    const out = {};
    for (const [key, prop] of Object.entries(props)) {
      if ("default" in prop) out[key] = prop.default;
      else if ("const" in prop) out[key] = prop.const;
    }
    if (Array.isArray(out.rules)) {
      collab.defaults = out;
      $("collab-reset").hidden = false;
    }
  } catch {
    collab.defaults = null;
  }
}

function setupTable() {
  $("collab-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    say("collab-status", "");
    markInvalid(null);
    const table = readRulesTable(collab.table || {});
    try {
      say("collab-error", "");
      const saved = await api("PUT", "/api/collaboration/table", table);
      collab.table = saved;
      renderRulesTable(saved);
      say("collab-status", "Saved.");
    } catch (err) {
      // keep the user's edits; point at the field the message names
      say("collab-error", err instanceof ApiError ? err.detail : String(err));
      if (err instanceof ApiError) markInvalid(err.detail);
    }
  });
  $("collab-reset").addEventListener("click", () => {
    if (!collab.defaults) return;
    renderRulesTable(collab.defaults);
    markInvalid(null);
    say("collab-error", "");
    say("collab-status", "Default table loaded: save it to apply.");
  });
}

// ------------------------------------------------------------------ start

async function loadAll() {
  await loadViewer();
  await Promise.all([loadDemos(), loadModels(), loadTable(), loadTableDefaults()]);
  document.body.dataset.ready = "true";
}

setupToken();
setupUpload();
setupFit();
setupRollout();
setupSim();
setupTable();
loadAll();
