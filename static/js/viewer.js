// The 3D view: the viser client in an iframe at the URL the server names, and the
// "Show in 3D" buttons of the tables.

import { $, busy, h, say } from "./dom.js";
import { api, guarded } from "./http.js";
import { state } from "./state.js";

// Pixel ratio the 3D view renders at when WebGL runs in software (no GPU, remote desktop):
// a quarter of the pixels doubles the frame rate there; with a GPU the client picks its own.
const SOFTWARE_DPR = 0.5;

/** Whether this browser's WebGL is a software renderer (SwiftShader, llvmpipe). */
function softwareWebGL() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return false;
    const ext = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch {
    return false;
  }
}

/** The viewer's address as the iframe opens it (a lower pixel ratio under software WebGL). */
export function viewerSrc(url) {
  if (!softwareWebGL()) return url;
  return `${url}${url.includes("?") ? "&" : "?"}fixedDpr=${SOFTWARE_DPR}`;
}

export async function loadViewer() {
  say("viewer-error", "");
  try {
    const info = await api("GET", "/api/viewer");
    state.viewerEnabled = Boolean(info && info.enabled && info.url);
    const frame = $("viewer-frame");
    frame.replaceChildren();
    if (state.viewerEnabled) {
      const loading = "Loading the 3D view…";
      say("viewer-status", loading);
      const iframe = h("iframe", { src: viewerSrc(info.url), title: "3D viewer", class: "viewer" });
      iframe.addEventListener("load", () => {
        if ($("viewer-status").textContent === loading) say("viewer-status", "");
      }, { once: true });
      frame.append(iframe);
    } else {
      say("viewer-status", "3D viewer not available (disabled on this server)");
    }
  } catch (err) {
    state.viewerEnabled = false;
    say("viewer-status", "3D viewer not available");
    if (err.status !== 404) say("viewer-error", err.detail);
  }
}

/** A "Show in 3D" button for a demo (kind "demo_id") or model ("model_id"); null without a viewer. */
export function showIn3dButton(kind, id, label) {
  if (!state.viewerEnabled) return null;
  return h("button", {
    type: "button",
    class: "secondary",
    "aria-label": `Show ${label} in 3D`,
    onclick: (ev) => busy(ev.currentTarget, () =>
      guarded("viewer-error", async () => {
        await api("POST", "/api/viewer/show", { [kind]: id });
        say("viewer-status", `Showing ${label} in the 3D view`);
        $("viewer").scrollIntoView({ block: "nearest" });
      })),
  }, "Show in 3D");
}
