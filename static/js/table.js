// The collaboration table editor: the table's fields and rules as a form, and back.
// Field paths match the API's messages ("min_stiffness", "origin[1]", "rules[2].rate"), so the
// input a 422 names can be marked.

const FIELD_LABELS = {
  axis_angle_deg: ["Task axis angle", "deg"],
  zone_threshold: ["Zone threshold", "m"],
  velocity_dead_band: ["Velocity dead band", "m/s"],
  min_stiffness: ["Minimum stiffness", "N/m"],
  max_stiffness: ["Maximum stiffness", "N/m"],
  initial_stiffness: ["Initial stiffness", "N/m"],
  lateral_stiffness: ["Lateral stiffness", "N/m"],
  normal_stiffness: ["Normal stiffness", "N/m"],
};
const ZONES = ["near_robot", "near_human", "any"];
const DIRECTIONS = ["toward_robot", "toward_human", "any"];
const ACTIONS = ["increase", "decrease", "compliant", "hold"];
const SKIP = new Set(["format", "version", "rules", "origin"]);

const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) node.setAttribute(k, String(v));
  for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return node;
}

function numberInput(path, value, label) {
  return el("input", {
    type: "number",
    step: "any",
    "data-path": path,
    id: `collab-${path.replace(/[^a-z0-9]+/gi, "-")}`,
    value: value === null || value === undefined ? "" : value,
    "aria-label": label,
  });
}

function select(path, options, value, label) {
  const node = el("select", { "data-path": path, "aria-label": label });
  const all = options.includes(value) || value === undefined ? options : [...options, value];
  for (const o of all) node.append(el("option", { value: o }, o.replaceAll("_", " ")));
  node.value = value ?? options[0];
  return node;
}

function ruleRow(rule, i) {
  const row = el("tr", { "data-row": i });
  const n = i + 1;
  row.append(
    el("td", {}, select(`rules[${i}].zone`, ZONES, rule.zone, `Rule ${n} zone`)),
    el("td", {}, select(`rules[${i}].direction`, DIRECTIONS, rule.direction,
      `Rule ${n} direction`)),
    el("td", {}, select(`rules[${i}].action`, ACTIONS, rule.action, `Rule ${n} action`)),
    el("td", {}, numberInput(`rules[${i}].target`, rule.target, `Rule ${n} target (N/m)`)),
    el("td", {}, numberInput(`rules[${i}].rate`, rule.rate, `Rule ${n} rate (N/m/s)`)));
  const remove = el("button", { type: "button", class: "secondary small",
    "aria-label": `Remove rule ${n}` }, "Remove");
  remove.addEventListener("click", () => {
    const current = readRulesTable({});
    current.rules.splice(i, 1);
    renderRules(current.rules);
  });
  row.append(el("td", {}, remove));
  return row;
}

function renderRules(rules) {
  const body = $("rules-table").tBodies[0];
  body.replaceChildren(...rules.map(ruleRow));
}

/** Fill the form from a table (as the API's GET/PUT return it). */
export function renderRulesTable(table) {
  const fields = $("collab-fields");
  fields.replaceChildren();
  for (const [key, value] of Object.entries(table)) {
    if (SKIP.has(key) || typeof value !== "number") continue;
    const [label, unit] = FIELD_LABELS[key] || [key.replaceAll("_", " "), ""];
    const text = unit ? `${label} (${unit})` : label;
    const input = numberInput(key, value, undefined);
    input.removeAttribute("aria-label");
    fields.append(el("label", { for: input.id }, text), input);
  }
  if (Array.isArray(table.origin)) {
    const group = el("fieldset", { class: "origin" }, el("legend", {}, "Task axis origin (m)"));
    ["x", "y", "z"].forEach((axis, i) => {
      const input = numberInput(`origin[${i}]`, table.origin[i], `Origin ${axis} (m)`);
      group.append(el("label", { for: input.id }, axis), input);
    });
    fields.append(group);
  }
  renderRules(Array.isArray(table.rules) ? table.rules : []);
  const add = $("rule-add");
  add.onclick = () => {
    const current = readRulesTable({});
    current.rules.push({ zone: "any", direction: "any", action: "hold", target: null, rate: null });
    renderRules(current.rules);
  };
}

function numberOrNull(text) {
  const t = text.trim();
  return t === "" ? null : Number(t);
}

/** The table the form holds now: `base` supplies format and version. */
export function readRulesTable(base) {
  const out = {};
  if (base.format !== undefined) out.format = base.format;
  if (base.version !== undefined) out.version = base.version;
  for (const input of $("collab-fields").querySelectorAll("input[data-path]")) {
    const path = input.dataset.path;
    const m = /^origin\[(\d)\]$/.exec(path);
    if (m) {
      out.origin = out.origin || [0, 0, 0];
      out.origin[Number(m[1])] = numberOrNull(input.value);
    } else {
      out[path] = numberOrNull(input.value);
    }
  }
  const rules = [];
  for (const row of $("rules-table").tBodies[0].rows) {
    const get = (name) => row.querySelector(`[data-path$=".${name}"]`);
    rules.push({
      zone: get("zone").value,
      direction: get("direction").value,
      action: get("action").value,
      target: numberOrNull(get("target").value),
      rate: numberOrNull(get("rate").value),
    });
  }
  out.rules = rules;
  return out;
}

/** Mark the inputs a 422 message names ("rules[0].rate: ..."); null clears every mark. */
export function markInvalid(detail) {
  const form = $("collab-form");
  for (const node of form.querySelectorAll("[aria-invalid]")) node.removeAttribute("aria-invalid");
  if (!detail) return;
  const head = String(detail).split(":")[0].trim();
  // "rules[1].zone/direction" names two fields
  const paths = head.includes("/") && head.includes(".")
    ? head.slice(head.lastIndexOf(".") + 1).split("/").map(
      (f) => `${head.slice(0, head.lastIndexOf("."))}.${f}`)
    : [head];
  let first = null;
  for (const path of paths) {
    for (const node of form.querySelectorAll("[data-path]")) {
      if (node.dataset.path === path || (path === "origin" && node.dataset.path.startsWith("origin"))) {
        node.setAttribute("aria-invalid", "true");
        node.setAttribute("aria-describedby", "collab-error");
        first = first || node;
      }
    }
  }
  if (first) first.focus();
}
