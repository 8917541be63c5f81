// DOM helpers: element builders and number formatting. Every server value is written with
// textContent (never innerHTML), so names cannot inject markup.

export const $ = (id) => document.getElementById(id);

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
  for (const child of children.flat(Infinity)) {
    if (child === undefined || child === null || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

const SVG_NS = "http://www.w3.org/2000/svg";

/** Create an SVG element: s("line", {x1: 0, ...}, "optional text"). */
export function s(tag, attrs = {}, text) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v !== undefined && v !== null) el.setAttribute(k, String(v));
  }
  if (text !== undefined) el.textContent = text;
  return el;
}

/** Set (or clear) the text of the element `id`. */
export function say(id, text) {
  $(id).textContent = text || "";
}

/** A number with `digits` significant digits; "–" for a missing value. */
export function fmt(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (typeof x !== "number") return String(x);
  if (x !== 0 && (Math.abs(x) < 1e-3 || Math.abs(x) >= 1e5)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

export function fmtDate(iso) {
  if (!iso) return "–";
  return String(iso).replace("T", " ").replace(/\.\d+Z?$/, "").replace(/Z$/, "");
}

/** A file name from a display name: "Drill skill (5 turns)" -> "drill-skill-5-turns". */
export function slug(name, fallback = "download") {
  const out = String(name || "")
    .normalize("NFKD")
    .replace(/[\u0300-\u036f]/g, "")
    .toLowerCase()
    .replace(/[^a-z0-9]+/g, "-")
    .replace(/^-+|-+$/g, "")
    .slice(0, 80)
    .replace(/-+$/, "");
  return out || fallback;
}

/**
 * Run `action` with `button` disabled (and marked busy) until it settles; a second click
 * while it runs does nothing.
 */
export async function busy(button, action) {
  if (button && button.disabled) return undefined;
  if (button) {
    button.disabled = true;
    button.setAttribute("aria-busy", "true");
  }
  try {
    return await action();
  } finally {
    if (button) {
      button.disabled = false;
      button.removeAttribute("aria-busy");
    }
  }
}
