// Demonstrations: the table, upload, and the fit form (options, the recording's plot with a
// selectable time range, the fit's result with its named errors).

import { $, busy, fmt, fmtDate, h, say, slug } from "./dom.js";
import { api, downloadLink, guarded } from "./http.js";
import { errorKinds, errorsTable, fitFacts, keptSpan, warningsList, warningsOf } from "./metrics.js";
import { recordingPlot } from "./plot.js";
import { emit, state } from "./state.js";
import { showIn3dButton } from "./viewer.js";

export async function loadDemos() {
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
          h("button", { type: "button", onclick: () => openFit(d), "aria-label": `Fit ${name}` },
            "Fit"),
          downloadLink(`/api/demos/${encodeURIComponent(d.id)}/mcap`, `${slug(name, d.id)}.mcap`,
            "MCAP", `Download the MCAP file of ${name}`, (msg) => say("demos-error", msg)),
          showIn3dButton("demo_id", d.id, name),
          h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Delete ${name}`,
            onclick: (ev) => deleteDemo(d, ev.currentTarget),
          }, "Delete"))));
  }
}

async function deleteDemo(d, button) {
  if (!window.confirm(`Delete the demonstration "${d.name || d.id}"?`)) return;
  await busy(button, () =>
    guarded("demos-error", () => api("DELETE", `/api/demos/${encodeURIComponent(d.id)}`)));
  if ($("fit-demo-id").value === d.id) $("fit-form").hidden = true;
  await loadDemos();
}

/** Fill the "what to read" choices from what the server finds in the chosen file. */
async function inspectChosen() {
  const file = $("upload-file").files[0];
  const box = $("upload-options");
  box.hidden = true;
  if (!file) return;
  const form = new FormData();
  form.append("file", file);
  let info;
  try {
    info = await api("POST", "/api/recordings/inspect", form);
  } catch {
    return; // the upload itself says what is wrong with the file
  }
  const fill = (id, values, first) => {
    $(id).replaceChildren(h("option", { value: "" }, first),
      ...values.map((v) => h("option", { value: v }, v)));
  };
  fill("upload-topic", info.pose_topics || [], "automatic");
  const frames = info.frame_names || [];
  fill("upload-child", frames, "–");
  fill("upload-parent", frames, "–");
  $("upload-markers").value = (info.markers || []).slice(0, 3).join(",");
  const topics = (info.topics || []).map((t) =>
    `${t.topic} (${t.schema}, ${t.messages} messages${t.rate_hz ? `, ${fmt(t.rate_hz)} Hz` : ""})`);
  const found = [`${info.format}:`, topics.join("; ")];
  if (frames.length) found.push(`/tf frames: ${frames.join(", ")}`);
  if (info.markers) found.push(`markers: ${info.markers.join(", ")}`);
  if (info.columns) found.push(`columns: ${info.columns.join(", ")}`);
  say("upload-found", found.filter(Boolean).join(" "));
  box.hidden = !(info.pose_topics?.length > 1 || frames.length || info.markers);
}

export function setupUpload() {
  // A bag, CSV or C3D is inspected when chosen; an MCAP file only when its upload is refused
  // (most hold one pose channel and need no choice).
  $("upload-file").addEventListener("change", () => {
    const file = $("upload-file").files[0];
    $("upload-options").hidden = true;
    if (file && !file.name.toLowerCase().endsWith(".mcap")) inspectChosen();
  });
  $("upload-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    say("upload-status", "");
    const file = $("upload-file").files[0];
    if (!file) {
      say("upload-error", "Choose a recording first.");
      return;
    }
    const form = new FormData();
    form.append("file", file);
    const name = $("upload-name").value.trim();
    if (name) form.append("name", name);
    if (!$("upload-options").hidden) {
      const fields = { topic: "upload-topic", parent_frame: "upload-parent",
        child_frame: "upload-child" };
      for (const [key, id] of Object.entries(fields)) {
        if ($(id).value) form.append(key, $(id).value);
      }
      if (file.name.toLowerCase().endsWith(".c3d") && $("upload-markers").value.trim()) {
        form.append("markers", $("upload-markers").value.trim());
      }
    }
    say("upload-status", "Uploading…");
    const demo = await busy($("upload-submit"), () =>
      guarded("upload-error", () => api("POST", "/api/demos", form)));
    if (demo === undefined) {
      say("upload-status", "");
      if ($("upload-options").hidden && /pose topics|frames found|parent_frame|markers/
        .test($("upload-error").textContent)) await inspectChosen();
      return;
    }
    say("upload-status", `Uploaded "${demo.name}" (${demo.n_samples} samples).`);
    $("upload-form").reset();
    $("upload-options").hidden = true;
    await loadDemos();
  });
}

// ------------------------------------------------------------------ fitting

const fit = { demo: null, plot: null };

/** Open the fit form for demo `d`, with its recording plotted; resolves when drawn. */
export async function openFit(d) {
  fit.demo = d;
  $("fit-demo-id").value = d.id;
  $("fit-title").textContent = `Fit a model to "${d.name || d.id}"`;
  for (const id of ["fit-start", "fit-end"]) $(id).value = "";
  $("fit-one-period").checked = false;
  // the other demonstrations, to fit together with this one
  $("fit-more-demos").replaceChildren(...state.demos.filter((o) => o.id !== d.id)
    .map((o) => h("option", { value: o.id }, o.name || o.id)));
  say("fit-status", "");
  say("fit-error", "");
  $("fit-result").replaceChildren();
  $("fit-form").hidden = false;
  $("fit-n-basis").focus();
  // the span the newest fit kept, else the periodic part the store found in the recording
  await drawRecording(d, latestSpan(d.id) || keptSpan(d));
}

/** Plot the recording of `d` with the kept span `span`, keeping the selected range. */
async function drawRecording(d, span) {
  $("fit-recording").replaceChildren(h("p", { class: "hint" }, "Loading the recording…"));
  const samples = await guarded("fit-error", () =>
    api("GET", `/api/demos/${encodeURIComponent(d.id)}/samples?max_points=3000`));
  if (fit.demo !== d) return;
  $("fit-recording").replaceChildren();
  if (!samples || !samples.t.length) return;
  fit.plot = recordingPlot(samples, {
    span,
    onSelect: (a, b) => {
      $("fit-start").value = a.toFixed(2);
      $("fit-end").value = b.toFixed(2);
    },
  });
  const [a, b] = [numberField("fit-start"), numberField("fit-end")];
  if (a !== undefined && b !== undefined) fit.plot.setSelection(a, b);
  $("fit-recording").append(fit.plot.figure);
}

/** The kept span the newest model of demo `id` reports, if any. */
function latestSpan(id) {
  const models = state.models.filter((m) => m.demo_id === id);
  for (const m of models.slice().reverse()) {
    const sp = keptSpan(m.metrics);
    if (sp) return sp;
  }
  return null;
}

function numberField(id) {
  const text = $(id).value.trim();
  return text === "" ? undefined : Number(text);
}

/** The fit options the form holds; unset ones are left out (the server's defaults apply). */
export function fitOptions() {
  const out = {};
  const n = numberField("fit-n-basis");
  if (n !== undefined) out.n_basis = n;
  const period = numberField("fit-period");
  if (period !== undefined) out.period_s = period;
  const start = numberField("fit-start");
  if (start !== undefined) out.start_s = start;
  const end = numberField("fit-end");
  if (end !== undefined) out.end_s = end;
  if ($("fit-one-period").checked) out.one_period = true;
  const orientation = $("fit-orientation").value;
  if (orientation) out.orientation = orientation;
  const regression = $("fit-regression").value;
  if (regression) out.regression = regression;
  const transport = $("fit-transport").value;
  if (transport) out.transport = transport === "true";
  return out;
}

/** Ids of the other demonstrations chosen to be fitted together with the form's one. */
export function moreDemoIds() {
  return Array.from($("fit-more-demos").selectedOptions, (o) => o.value);
}

/** Each demonstration's kept span, when several were fitted together (else null). */
function demoSpans(m) {
  if (!Array.isArray(m.demos) || m.demos.length < 2) return null;
  const name = (id) => {
    const d = state.demos.find((o) => o.id === id);
    return d ? d.name || d.id : id;
  };
  return h("table", { class: "demo-spans" },
    h("caption", {}, "Demonstrations fitted together: the span each one kept"),
    h("thead", {}, h("tr", {}, ["Demonstration", "Kept span", "Cycles", "Period"]
      .map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, m.demos.map((d) => h("tr", { "data-demo": d.demo_id || "" },
      h("th", { scope: "row" }, name(d.demo_id)),
      h("td", { class: "num" }, d.span ? `${fmt(d.span.start_s)} s to ${fmt(d.span.end_s)} s` : "–"),
      h("td", { class: "num" }, d.n_cycles),
      h("td", { class: "num" }, `${fmt(d.period_s)} s`)))));
}

/** The result of a fit: facts, warnings, the named errors and the next steps. */
export function fitResultView(model, demo) {
  const m = model.metrics || {};
  const kinds = errorKinds(m);
  const scene = demo && ["drill", "saw"].includes(demo.scene) ? demo.scene : null;
  return [
    fitFacts(model),
    warningsList(warningsOf(m)),
    demoSpans(m),
    kinds.length ? errorsTable(kinds, "How well the model reproduces the demonstration") : null,
    h("div", { class: "buttons" },
      h("button", {
        type: "button",
        "aria-label": `Compare ${model.name || model.id} with its demonstration`,
        onclick: () => emit("compare", model),
      }, "Compare with the demonstration"),
      h("button", {
        type: "button",
        class: "secondary",
        "aria-label": `Replay ${model.name || model.id}${scene ? ` in the ${scene} scene` : ""}`,
        onclick: () => emit("replay", model, scene),
      }, scene ? `Replay in the ${scene} scene` : "Replay in the simulation")),
  ];
}

export function setupFit() {
  $("fit-cancel").addEventListener("click", () => {
    $("fit-form").hidden = true;
    fit.demo = null;
  });
  $("fit-clear-range").addEventListener("click", () => {
    $("fit-start").value = "";
    $("fit-end").value = "";
    if (fit.plot) fit.plot.setSelection(0, 0);
  });
  $("fit-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    await submitFit();
  });
}

/** Fit the demo the form is open for, with its options; resolves to the model (or undefined). */
export async function submitFit() {
  const demo = fit.demo;
  $("fit-result").replaceChildren();
  say("fit-status", "Fitting…");
  const more = moreDemoIds();
  const body = more.length
    ? { demo_ids: [$("fit-demo-id").value, ...more], ...fitOptions() }
    : { demo_id: $("fit-demo-id").value, ...fitOptions() };
  const model = await busy($("fit-submit"), () =>
    guarded("fit-error", () => api("POST", "/api/models", body)));
  if (model === undefined) {
    say("fit-status", "");
    return undefined;
  }
  say("fit-status", `Fitted model "${model.name}".`);
  $("fit-result").append(...fitResultView(model, demo).filter(Boolean));
  await emit("models");
  // the fit's kept span now shows on the recording
  const span = keptSpan(model.metrics);
  if (span && demo && fit.demo === demo) await drawRecording(demo, span);
  return model;
}
