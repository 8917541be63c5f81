// Plots written by hand in SVG (no library, the page works offline): small panels of one
// quantity each, against phase (demo points vs reproduction line, as in Fig. 7 of the
// Riemannian periodic DMP paper) or against time (the recording, with a draggable range).

import { h, s, fmt } from "./dom.js";

export const COLORS = { demo: "#1f5fa8", rollout: "#d35400", span: "#1e8449" };

const PW = 300; // panel width and height in SVG units (scaled to the grid cell)
const PH = 170;
const M = { left: 52, right: 10, top: 22, bottom: 34 };
const REC_W = 900; // the recording's panels: wide, one above the other
const REC_H = 140;
const MAX_POINTS = 700; // demo points drawn per panel
/** Smallest y range drawn per unit, so a constant channel shows flat, not amplified noise. */
const MIN_SPAN = { m: 2e-3, rad: 2e-3, "N/m": 2 };

const NICE = [1, 2, 2.5, 5];

function ticksAt(lo, hi, step) {
  const out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return out;
}

/** About `n` round tick values covering [lo, hi], never fewer than two. */
export function niceTicks(lo, hi, n = 4) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / n;
  let e = Math.floor(Math.log10(raw));
  let i = NICE.findIndex((f) => f * 10 ** e >= raw);
  if (i < 0) [e, i] = [e + 1, 0];
  let out = ticksAt(lo, hi, NICE[i] * 10 ** e);
  // a range just short of two steps holds one tick only (a lone "0"): take finer steps
  for (let k = 0; out.length < 2 && k < 8; k += 1) {
    if (i === 0) [e, i] = [e - 1, NICE.length - 1];
    else i -= 1;
    out = ticksAt(lo, hi, NICE[i] * 10 ** e);
  }
  return out;
}

/** A tick's label with as many decimals as its step needs (0.0005, not 5.00e-4). */
export function tickLabel(v, step) {
  if (v === 0) return "0";
  if (!(step > 0) || Math.abs(v) >= 1e5 || Math.abs(v) < 1e-6) return fmt(v);
  const digits = Math.max(0, Math.ceil(-Math.log10(step) - 1e-9) + (/25/.test(String(step)) ? 1 : 0));
  return v.toFixed(Math.min(digits, 8));
}

function extent(arrays, minSpan) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const a of arrays) {
    for (const v of a) {
      if (Number.isFinite(v)) {
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
  }
  if (!Number.isFinite(lo)) return [-minSpan, minSpan];
  if (hi - lo < minSpan) {
    // a (nearly) constant quantity: centre it in a span that shows it is flat
    const mid = (lo + hi) / 2;
    const half = Math.max(minSpan, Math.abs(mid) * 0.02) / 2;
    return [mid - half, mid + half];
  }
  const pad = (hi - lo) * 0.06;
  return [lo - pad, hi + pad];
}

function thin(x, y, max) {
  if (x.length <= max) return { x, y };
  const step = x.length / max;
  const ix = Array.from({ length: max }, (_, i) => Math.floor(i * step));
  return { x: ix.map((i) => x[i]), y: ix.map((i) => y[i]) };
}

/**
 * One panel: `series` are {name, kind: "line" | "points", x, y, cls}; the x axis spans
 * `xDomain` with tick labels `xTicks` ([value, label] pairs); the y axis is labelled
 * `label (unit)`. Returns the <svg>; its `data-x0/x1` and `data-px0/px1` map pixels to x.
 */
export function panel({
  label, unit, xDomain, xTicks, xLabel, series, extraClass = "", width = PW, height = PH,
}) {
  const [x0, x1] = xDomain;
  const [lo, hi] = extent(series.map((sr) => sr.y), MIN_SPAN[unit] || 1e-6);
  const X = (v) => M.left + ((v - x0) / (x1 - x0)) * (width - M.left - M.right);
  const Y = (v) => M.top + (1 - (v - lo) / (hi - lo)) * (height - M.top - M.bottom);
  const svg = s("svg", {
    viewBox: `0 0 ${width} ${height}`,
    class: `plot ${extraClass}`.trim(),
    role: "img",
    "aria-label": `${label} (${unit}) against ${xLabel}`,
    "data-quantity": label,
    "data-unit": unit,
  });
  svg.append(s("title", {}, `${label} (${unit}) against ${xLabel}`));
  svg.append(s("rect", {
    x: M.left, y: M.top, width: width - M.left - M.right, height: height - M.top - M.bottom,
    class: "panel",
  }));
  const yTicks = niceTicks(lo, hi, 3);
  const yStep = yTicks.length > 1 ? yTicks[1] - yTicks[0] : 0;
  for (const v of yTicks) {
    const y = Y(v).toFixed(1);
    svg.append(s("line", { x1: M.left, x2: width - M.right, y1: y, y2: y, class: "grid" }));
    svg.append(s("text", { x: M.left - 4, y: Number(y) + 3.5, "text-anchor": "end", class: "tick" },
      tickLabel(v, yStep)));
  }
  for (const [v, text] of xTicks) {
    const x = X(v).toFixed(1);
    svg.append(s("line", { x1: x, x2: x, y1: M.top, y2: height - M.bottom, class: "grid" }));
    svg.append(s("text", { x, y: height - M.bottom + 13, "text-anchor": "middle", class: "tick" }, text));
  }
  svg.append(s("text", { x: M.left, y: 14, class: "axis" }, `${label} (${unit})`));
  svg.append(s("text", { x: (M.left + width - M.right) / 2, y: height - 4, "text-anchor": "middle",
    class: "tick" }, xLabel));
  for (const sr of series) {
    if (!sr.x.length) continue;
    if (sr.kind === "points") {
      const t = thin(sr.x, sr.y, MAX_POINTS);
      const d = t.x.map((v, i) => `M${X(v).toFixed(1)} ${Y(t.y[i]).toFixed(1)}h0`).join("");
      svg.append(s("path", { d, class: `points ${sr.cls}`, "data-series": sr.name }));
    } else {
      const pts = sr.x.map((v, i) => `${X(v).toFixed(1)},${Y(sr.y[i]).toFixed(1)}`).join(" ");
      svg.append(s("polyline", { points: pts, class: `line ${sr.cls}`, "data-series": sr.name }));
    }
  }
  svg.dataset.x0 = String(x0);
  svg.dataset.x1 = String(x1);
  svg.dataset.px0 = String(M.left);
  svg.dataset.px1 = String(width - M.right);
  svg.dataset.width = String(width);
  return svg;
}

/** A legend: items are {name, cls, kind}; drawn as the panels draw them. */
export function legend(items) {
  return h("ul", { class: "legend", "aria-label": "Legend" },
    items.map((it) => {
      const sw = s("svg", { viewBox: "0 0 28 10", width: 28, height: 10, "aria-hidden": "true" });
      sw.append(it.kind === "points"
        ? s("path", { d: "M4 5h0M11 5h0M18 5h0M25 5h0", class: `points ${it.cls}` })
        : it.kind === "band"
          ? s("rect", { x: 0, y: 0, width: 28, height: 10, class: it.cls })
          : s("polyline", { points: "0,5 28,5", class: `line ${it.cls}` }));
      return h("li", {}, sw, " ", it.name);
    }));
}

/** A figure: title, legend, a grid of panels, a caption. */
export function figure(title, legendItems, panels, caption, attrs = {}) {
  return h("figure", { class: "plots", ...attrs },
    h("h4", {}, title),
    legend(legendItems),
    h("div", { class: "panel-grid" }, panels),
    caption ? h("figcaption", {}, caption) : null);
}

// ------------------------------------------------------------------ rotations (w, x, y, z)

function qmul(a, b) {
  return [
    a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
  ];
}

/** The mean rotation of unit quaternions (sign-aligned chordal mean: exact enough to plot). */
export function meanQuaternion(qs) {
  const ref = qs[0];
  const m = [0, 0, 0, 0];
  for (const q of qs) {
    const sign = q[0] * ref[0] + q[1] * ref[1] + q[2] * ref[2] + q[3] * ref[3] < 0 ? -1 : 1;
    for (let k = 0; k < 4; k++) m[k] += sign * q[k];
  }
  const n = Math.hypot(...m) || 1;
  return m.map((v) => v / n);
}

/** Rotation vector (rad) of mean⁻¹ q, its length the rotation angle from the mean. */
export function rotationFromMean(q, mean) {
  let r = qmul([mean[0], -mean[1], -mean[2], -mean[3]], q);
  if (r[0] < 0) r = r.map((v) => -v);
  const nv = Math.hypot(r[1], r[2], r[3]);
  if (nv < 1e-12) return [2 * r[1], 2 * r[2], 2 * r[3]];
  const angle = 2 * Math.atan2(nv, r[0]);
  return [r[1] * angle / nv, r[2] * angle / nv, r[3] * angle / nv];
}

// ------------------------------------------------------------------ demo vs reproduction

const STIFFNESS = [["Kxx", 0, 0], ["Kyy", 1, 1], ["Kzz", 2, 2], ["Kxy", 0, 1], ["Kxz", 0, 2],
  ["Kyz", 1, 2]];

/**
 * Phase (0..1) of each demo time. The rollout starts at phase 0 and the API compares demo
 * time t with rollout time t - t[0] + shift, so t sits at phase ((t - t[0] + shift) mod P) / P.
 */
export function demoPhase(t, tStart, periodS, shiftS) {
  return t.map((v) => {
    const p = ((v - tStart + shiftS) % periodS) / periodS;
    return p < 0 ? p + 1 : p;
  });
}

/** Indices of `t` inside the kept span (seconds from `tStart`); all when there is none. */
function inSpan(t, tStart, span) {
  const idx = [];
  t.forEach((v, i) => {
    const rel = v - tStart;
    if (!span || (rel >= span.start_s - 1e-9 && rel <= span.end_s + 1e-9)) idx.push(i);
  });
  return idx;
}

const PHASE_TICKS = [[0, "0"], [0.25, "0.25"], [0.5, "0.5"], [0.75, "0.75"], [1, "1"]];

/**
 * Figures of position, orientation and stiffness against phase: the demo's samples (inside
 * the kept span `span`, folded onto one period with `shiftS`) as points and the reproduction's
 * first period as a line. `samples` may be null (the demo is gone): the reproduction alone.
 */
export function comparisonFigures(samples, roll, { shiftS, span } = {}) {
  const P = roll.period_s;
  const rIdx = [];
  roll.t.forEach((t, i) => {
    if (t <= P + 1e-9) rIdx.push(i);
  });
  const rPhase = rIdx.map((i) => roll.t[i] / P);
  const haveDemo = Boolean(samples && samples.t && samples.t.length && shiftS !== null &&
    shiftS !== undefined);
  const tStart = haveDemo ? samples.t[0] : 0;
  const dIdx = haveDemo ? inSpan(samples.t, tStart, span) : [];
  const dPhase = haveDemo ? demoPhase(dIdx.map((i) => samples.t[i]), tStart, P, shiftS) : [];
  const xLabel = `phase (1 = ${fmt(P)} s)`;
  const items = [
    ...(haveDemo ? [{ name: "demonstration (samples)", cls: "demo", kind: "points" }] : []),
    { name: "reproduction", cls: "rollout", kind: "line" },
  ];
  const mk = (label, unit, demoY, rollY) => panel({
    label, unit, xLabel, xDomain: [0, 1], xTicks: PHASE_TICKS,
    series: [
      { name: "demonstration", kind: "points", cls: "demo", x: dPhase, y: demoY },
      { name: "reproduction", kind: "line", cls: "rollout", x: rPhase, y: rollY },
    ],
  });
  const spanText = span ? ` of the kept span ${fmt(span.start_s)}–${fmt(span.end_s)} s` : "";
  const demoText = haveDemo
    ? `Points: the demonstration's samples${spanText}, folded onto one period by time.`
    : "The demonstration is not available: the reproduction alone.";
  const figs = [];
  if (roll.position) {
    const pos = ["x", "y", "z"].map((name, k) => mk(name, "m",
      dIdx.map((i) => samples.position[i][k]), rIdx.map((i) => roll.position[i][k])));
    figs.push(figure("Position", items, pos, `${demoText} Line: the reproduction's first period.`,
      { "data-channel": "position" }));
  }
  if (roll.orientation) {
    const ref = haveDemo && samples.orientation ? samples.orientation : roll.orientation;
    const mean = meanQuaternion(ref);
    const dr = haveDemo && samples.orientation
      ? dIdx.map((i) => rotationFromMean(samples.orientation[i], mean)) : [];
    const rr = rIdx.map((i) => rotationFromMean(roll.orientation[i], mean));
    const ori = ["θx", "θy", "θz"].map((name, k) => mk(name, "rad",
      dr.map((v) => v[k]), rr.map((v) => v[k])));
    const angle = mk("angle from mean", "rad", dr.map((v) => Math.hypot(...v)),
      rr.map((v) => Math.hypot(...v)));
    figs.push(figure("Orientation", items, [...ori, angle],
      "Rotation from the demonstration's mean orientation, as a rotation vector (θx, θy, θz) " +
      "and its angle.", { "data-channel": "orientation" }));
  }
  if (roll.stiffness) {
    const kt = haveDemo && samples.stiffness ? samples.stiffness_t : [];
    const kIdx = haveDemo && samples.stiffness ? inSpan(kt, tStart, span) : [];
    const kPhase = demoPhase(kIdx.map((i) => kt[i]), tStart, P, haveDemo ? shiftS : 0);
    const stiff = STIFFNESS.map(([name, a, b]) => panel({
      label: name, unit: "N/m", xLabel, xDomain: [0, 1], xTicks: PHASE_TICKS,
      series: [
        { name: "demonstration", kind: "points", cls: "demo", x: kPhase,
          y: kIdx.map((i) => samples.stiffness[i][a][b]) },
        { name: "reproduction", kind: "line", cls: "rollout", x: rPhase,
          y: rIdx.map((i) => roll.stiffness[i][a][b]) },
      ],
    }));
    figs.push(figure("Stiffness", items, stiff,
      "The six components of the symmetric stiffness matrix.", { "data-channel": "stiffness" }));
  }
  return figs;
}

// ------------------------------------------------------------------ the recording

/**
 * The recording's position against time, with the kept span shaded. Dragging across any
 * panel selects a time range: `onSelect(startS, endS)` gets seconds from the recording's
 * start. Returns {figure, setSelection(startS, endS)}.
 */
export function recordingPlot(samples, { span, onSelect } = {}) {
  const t0 = samples.t[0];
  const rel = samples.t.map((v) => v - t0);
  const T = rel[rel.length - 1] || 1;
  const ticks = niceTicks(0, T, 10).map((v) => [v, fmt(v)]);
  const panels = ["x", "y", "z"].map((name, k) => panel({
    label: name, unit: "m", xLabel: "time (s)", xDomain: [0, T], xTicks: ticks,
    extraClass: "recording", width: REC_W, height: REC_H,
    series: [{ name: "recording", kind: "line", cls: "demo", x: rel,
      y: samples.position.map((p) => p[k]) }],
  }));
  const X = (svg, v) => {
    const px0 = Number(svg.dataset.px0);
    const px1 = Number(svg.dataset.px1);
    return px0 + (v / T) * (px1 - px0);
  };
  const band = (svg, cls, a, b) => {
    const r = s("rect", { class: cls, y: M.top, height: REC_H - M.top - M.bottom });
    const place = (lo, hi) => {
      r.setAttribute("x", X(svg, lo).toFixed(1));
      r.setAttribute("width", Math.max(0, X(svg, hi) - X(svg, lo)).toFixed(1));
    };
    place(a, b);
    svg.insertBefore(r, svg.querySelector(".panel").nextSibling);
    return place;
  };
  if (span) for (const svg of panels) band(svg, "span", span.start_s, span.end_s);
  const selections = panels.map((svg) => {
    const place = band(svg, "selection", 0, 0);
    return place;
  });
  const setSelection = (a, b) => {
    for (const [i, svg] of panels.entries()) {
      svg.querySelector("rect.selection").toggleAttribute("hidden", !(b > a));
      selections[i](a, b);
    }
  };
  setSelection(0, 0);
  const timeAt = (svg, ev) => {
    const box = svg.getBoundingClientRect();
    const scale = Number(svg.dataset.width) / box.width;
    const px = (ev.clientX - box.left) * scale;
    const px0 = Number(svg.dataset.px0);
    const px1 = Number(svg.dataset.px1);
    return Math.min(T, Math.max(0, ((px - px0) / (px1 - px0)) * T));
  };
  for (const svg of panels) {
    let from = null;
    svg.addEventListener("pointerdown", (ev) => {
      if (ev.button !== 0) return;
      from = timeAt(svg, ev);
      svg.setPointerCapture(ev.pointerId);
      setSelection(from, from);
      ev.preventDefault();
    });
    svg.addEventListener("pointermove", (ev) => {
      if (from === null) return;
      const at = timeAt(svg, ev);
      setSelection(Math.min(from, at), Math.max(from, at));
    });
    const finish = (ev) => {
      if (from === null) return;
      const at = timeAt(svg, ev);
      const [a, b] = [Math.min(from, at), Math.max(from, at)];
      from = null;
      if (b - a > T / 200) {
        setSelection(a, b);
        if (onSelect) onSelect(a, b);
      } else {
        setSelection(0, 0);
      }
    };
    svg.addEventListener("pointerup", finish);
    svg.addEventListener("pointercancel", () => {
      from = null;
    });
  }
  const items = [{ name: "recorded position", cls: "demo", kind: "line" }];
  if (span) items.push({ name: "kept span (periodic part)", cls: "span", kind: "band" });
  items.push({ name: "your selection", cls: "selection", kind: "band" });
  const fig = figure("The recording", items, panels,
    "Drag across a panel to choose the time range to fit (it fills Start and End).",
    { "data-channel": "recording", class: "plots recording" });
  return { figure: fig, setSelection };
}
