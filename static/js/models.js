// Models: the table, downloads, and the rollout form that compares a model with its
// demonstration (errors with their names, plots against phase).

import { $, busy, fmt, fmtDate, h, say, slug } from "./dom.js";
import { api, downloadLink, guarded } from "./http.js";
import { ROLLOUT_ERRORS, errorKinds, errorsTable, keptSpan, meanErrorText } from "./metrics.js";
import { comparisonFigures } from "./plot.js";
import { state } from "./state.js";
import { showIn3dButton } from "./viewer.js";

export async function loadModels() {
  const models = await guarded("models-error", () => api("GET", "/api/models"));
  if (models === undefined) return;
  state.models = models;
  renderModels();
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
          downloadLink(`/api/models/${encodeURIComponent(m.id)}`, `${slug(name, m.id)}.json`, "JSON",
            `Download the model JSON of ${name}`, (msg) => say("models-error", msg)),
          showIn3dButton("model_id", m.id, name),
          h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Delete ${name}`,
            onclick: (ev) => deleteModel(m, ev.currentTarget),
          }, "Delete"))));
  }
  const select = $("replay-model");
  const chosen = select.value;
  select.replaceChildren(
    ...state.models.map((m) => h("option", { value: m.id }, m.name || m.id)));
  if (state.models.some((m) => m.id === chosen)) select.value = chosen;
}

async function deleteModel(m, button) {
  if (!window.confirm(`Delete the model "${m.name || m.id}"?`)) return;
  await busy(button, () =>
    guarded("models-error", () => api("DELETE", `/api/models/${encodeURIComponent(m.id)}`)));
  if ($("rollout-model-id").value === m.id) $("rollout-form").hidden = true;
  await loadModels();
}

// ------------------------------------------------------------------ rollout and comparison

export function openRollout(m) {
  $("rollout-model-id").value = m.id;
  $("rollout-title").textContent = `Roll out "${m.name || m.id}"`;
  say("rollout-status", "");
  say("rollout-error", "");
  $("rollout-result").replaceChildren();
  $("rollout-form").hidden = false;
  $("rollout-periods").focus();
}

/** Run the rollout the form describes and show it against the demonstration. */
async function runRollout() {
  const id = $("rollout-model-id").value;
  const summary = state.models.find((m) => m.id === id) || {};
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
  say("rollout-status", `${roll.t.length} samples: ${fmt(roll.periods)} periods of ` +
    `${fmt(roll.period_s)} s at ${fmt(roll.dt * 1000)} ms steps.` +
    (roll.note ? ` Chosen to fit: ${roll.note}.` : ""));
  const span = keptSpan(roll) || keptSpan(summary.metrics);
  const kinds = errorKinds({ errors: roll.errors }, ROLLOUT_ERRORS);
  if (kinds.length) {
    const where = span ? ` (its kept span, ${fmt(span.start_s)} to ${fmt(span.end_s)} s)` : "";
    out.append(errorsTable(kinds, `Rollout against the demonstration${where}`));
  } else {
    out.append(h("p", { class: "hint" },
      "No errors: the demonstration is gone or the rollout is shorter than one period."));
  }
  // the fit's own errors, by name, next to the rollout's
  const fitKinds = roll.fit ? errorKinds(roll.fit, null) : [];
  if (fitKinds.length) out.append(errorsTable(fitKinds, "The fit's errors"));
  let samples = null;
  if (roll.demo_id && roll.phase_shift_s !== null && roll.phase_shift_s !== undefined) {
    samples = await guarded("rollout-error", () =>
      api("GET", `/api/demos/${encodeURIComponent(roll.demo_id)}/samples?max_points=4000`));
  }
  const figs = comparisonFigures(samples || null, roll, {
    shiftS: roll.phase_shift_s,
    span,
  });
  out.append(h("div", { class: "comparison" }, figs));
}

export function setupRollout() {
  $("rollout-cancel").addEventListener("click", () => {
    $("rollout-form").hidden = true;
  });
  $("rollout-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    await busy($("rollout-submit"), runRollout);
  });
}

/** Open the rollout of `model` and run it (the "compare" step after a fit). */
export async function compareModel(model) {
  openRollout(model);
  await busy($("rollout-submit"), runRollout);
  $("rollout-form").scrollIntoView({ block: "start" });
}

