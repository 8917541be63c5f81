// rpdmp studio: the browser page's entry point. Native ES modules, no build step, no
// external requests. Wires the panels together and asks for the token when the server needs one.

import { $, say } from "./dom.js";
import { ApiError, setUnauthorizedHandler, signIn } from "./http.js";
import { loadTable, loadTableDefaults, setupTable } from "./collab.js";
import { loadDemos, openFit, setupFit, setupUpload, submitFit } from "./demos.js";
import { compareModel, loadModels, setupRollout } from "./models.js";
import { replayModel, setupSim } from "./sim.js";
import { on } from "./state.js";
import { loadViewer } from "./viewer.js";

function showTokenPanel(detail, hadToken) {
  $("token-panel").hidden = false;
  say("token-error", hadToken ? detail : "");
}

function setupToken() {
  setUnauthorizedHandler(showTokenPanel);
  $("token-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const value = $("token-input").value.trim();
    if (!value) return;
    const button = $("token-submit");
    button.disabled = true;
    try {
      await signIn(value);
    } catch (err) {
      say("token-error", err instanceof ApiError ? err.detail : String(err));
      return;
    } finally {
      button.disabled = false;
    }
    $("token-input").value = "";
    $("token-panel").hidden = true;
    say("token-error", "");
    await loadAll();
  });
}

async function loadAll() {
  await loadViewer();
  await Promise.all([loadDemos(), loadModels(), loadTable(), loadTableDefaults()]);
  document.body.dataset.ready = "true";
}

on("demos", loadDemos);
on("models", loadModels);
on("compare", compareModel);
on("replay", replayModel);
on("fit-and-compare", async (demo) => {
  await openFit(demo);
  $("fit-form").scrollIntoView({ block: "start" });
  const model = await submitFit();
  if (model) await compareModel(model);
});

setupToken();
setupUpload();
setupFit();
setupRollout();
setupSim();
setupTable();
loadAll();
