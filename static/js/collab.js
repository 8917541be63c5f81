// The collaboration table panel: load, edit, save (with the table's ETag, so two editors
// cannot silently overwrite each other), reset to the schema's defaults.

import { $, say } from "./dom.js";
import { ApiError, api, guarded, request } from "./http.js";
import { markInvalid, readRulesTable, renderRulesTable } from "./table.js";

const collab = { table: null, defaults: null, etag: null };

export async function loadTable() {
  const res = await guarded("collab-error", () => request("GET", "/api/collaboration/table"));
  if (res === undefined) return;
  collab.table = res.data;
  collab.etag = res.headers.get("ETag");
  renderRulesTable(res.data);
  say("collab-status", "");
}

/** The library's JSON Schema carries every field's default: the reset button uses it. */
export async function loadTableDefaults() {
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

async function save() {
  say("collab-status", "");
  markInvalid(null);
  const table = readRulesTable(collab.table || {});
  const headers = collab.etag ? { "If-Match": collab.etag } : {};
  try {
    say("collab-error", "");
    const res = await request("PUT", "/api/collaboration/table", table, headers);
    collab.table = res.data;
    collab.etag = res.headers.get("ETag") || null;
    renderRulesTable(res.data);
    say("collab-status", "Saved.");
  } catch (err) {
    if (err instanceof ApiError && err.status === 412) {
      // someone saved in between: show their table, say so (the user's edits are not applied)
      await loadTable();
      say("collab-error",
        "Someone else changed the table since it was loaded: it now shows their version. " +
        "Make your changes again and save.");
      return;
    }
    // keep the user's edits; point at the field the message names
    say("collab-error", err instanceof ApiError ? err.detail : String(err));
    if (err instanceof ApiError) markInvalid(err.raw); // the field path names the input
  }
}

export function setupTable() {
  $("collab-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const button = $("collab-save");
    if (button.disabled) return;
    button.disabled = true;
    try {
      await save();
    } finally {
      button.disabled = false;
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
