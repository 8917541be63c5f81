// HTTP: JSON requests to the studio's API, the access token, downloads.
//
// Signing in: the token is posted to /api/session, which answers with an HttpOnly cookie that
// the browser then sends with every request (the page never keeps the token). A server without
// that endpoint gets the older behaviour: the token is kept in sessionStorage and sent as
// `Authorization: Bearer <token>`.

import { h } from "./dom.js";

const TOKEN_KEY = "rpdmp-token";

export class ApiError extends Error {
  /** `detail`: the server's message in the page's words; `raw`: as the server sent it. */
  constructor(status, detail, raw = detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
    this.raw = raw;
  }
}

/** Called with the API's message when a request is refused for want of a token (401). */
let onUnauthorized = () => {};
export function setUnauthorizedHandler(fn) {
  onUnauthorized = fn;
}

function bearerToken() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

export function hasBearerToken() {
  return Boolean(bearerToken());
}

export function authHeaders() {
  const t = bearerToken();
  return t ? { Authorization: `Bearer ${t}` } : {};
}

/** Field names in words, where underscores to spaces do not say it. */
const FIELD_WORDS = {
  n_basis: "number of basis functions",
  start_s: "start",
  end_s: "end",
  period_s: "period",
  dt: "time step",
  demo_id: "demonstration",
  demo_ids: "demonstrations",
  model_id: "model",
  partner_rate: "partner's rate",
  max_points: "number of points",
};

function pieceWords(piece) {
  const row = /^([a-z_]+?)s?\[(\d+)\]$/.exec(piece);
  if (row) return `${row[1].replaceAll("_", " ")} ${Number(row[2]) + 1}`;
  return FIELD_WORDS[piece] || piece.replaceAll("_", " ");
}

/**
 * A server message in the page's words: a leading field path (`body.periods: `,
 * `start_s, end_s: `, `rules[4].zone/direction: `) becomes words (`Periods: `, `Start and
 * end: `, `Rule 5, zone and direction: `), and row indices in the text count from 1.
 */
export function inWords(detail) {
  if (typeof detail !== "string") return detail;
  const m = /^([a-z_][a-z0-9_.[\]/, ]*?): ([\s\S]*)$/.exec(detail);
  let text = detail;
  if (m && /[_.[\]]|^[a-z]+$/.test(m[1])) {
    const where = m[1].replace(/^(body|query|path)\./, "").split(/,\s*/)
      .map((part) => part.split(".").map((p) => p.split("/").map(pieceWords).join(" and "))
        .join(", "))
      .join(" and ");
    text = `${where.charAt(0).toUpperCase()}${where.slice(1)}: ${m[2]}`;
  }
  return text.replace(/\b([a-z]+?)s\[(\d+)\]/g, (_, name, i) => `${name} ${Number(i) + 1}`);
}

function detailText(body, status) {
  if (body && body.detail !== undefined) {
    return typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail);
  }
  return `HTTP ${status}`;
}

/**
 * fetch with the credentials; JSON in and out. Resolves to {data, status, headers};
 * throws ApiError with the API's detail text on any non-2xx answer.
 */
export async function request(method, path, body, extraHeaders = {}) {
  const init = { method, credentials: "same-origin", headers: { ...authHeaders(), ...extraHeaders } };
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
  if (res.status === 401) onUnauthorized(detailText(data, res.status), hasBearerToken());
  if (!res.ok) {
    const raw = detailText(data, res.status);
    throw new ApiError(res.status, inWords(raw), raw);
  }
  return { data, status: res.status, headers: res.headers };
}

/** The JSON body of a successful request (see `request`). */
export async function api(method, path, body) {
  return (await request(method, path, body)).data;
}

/**
 * Sign in with `token`: "cookie" when the server set a session cookie, "bearer" when it has
 * no session endpoint and the token goes in a header. Throws ApiError when it is refused.
 */
export async function signIn(token) {
  let res;
  try {
    res = await fetch("/api/session", {
      method: "POST",
      credentials: "same-origin",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ token }),
    });
  } catch (err) {
    throw new ApiError(0, `cannot reach the server: ${err.message}`);
  }
  if (res.status === 404 || res.status === 405) {
    sessionStorage.setItem(TOKEN_KEY, token);
    return "bearer";
  }
  if (!res.ok) {
    let data = null;
    try {
      data = await res.json();
    } catch {
      data = null;
    }
    throw new ApiError(res.status, detailText(data, res.status));
  }
  sessionStorage.removeItem(TOKEN_KEY);
  return "cookie";
}

/** Save `blob` as the file `filename` (the browser's download). */
export function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = h("a", { href: url, download: filename, hidden: true });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

/**
 * A download link saved as `filename`. The file is fetched by the page (the server's own
 * file name would win over the link's, and a header token cannot ride on a plain link).
 * Errors go to `onError(message)`.
 */
export function downloadLink(href, filename, text, label, onError = () => {}) {
  const link = h("a", { href, download: filename, class: "button-link", "aria-label": label }, text);
  link.addEventListener("click", async (ev) => {
    ev.preventDefault();
    if (link.getAttribute("aria-busy") === "true") return;
    link.setAttribute("aria-busy", "true");
    try {
      const res = await fetch(href, { credentials: "same-origin", headers: authHeaders() });
      if (!res.ok) {
        let detail = `HTTP ${res.status}`;
        try {
          detail = detailText(await res.json(), res.status);
        } catch {
          /* not JSON: keep the status */
        }
        if (res.status === 401) onUnauthorized(detail, hasBearerToken());
        onError(`download of ${filename} failed: ${detail}`);
        return;
      }
      saveBlob(await res.blob(), filename);
    } catch (err) {
      onError(`download of ${filename} failed: ${err.message}`);
    } finally {
      link.removeAttribute("aria-busy");
    }
  });
  return link;
}

/** Run an action, showing its error (the API's detail) in the element `errorId`. */
export async function guarded(errorId, action) {
  const el = document.getElementById(errorId);
  el.textContent = "";
  try {
    return await action();
  } catch (err) {
    el.textContent = err instanceof ApiError ? err.detail : String(err);
    return undefined;
  }
}
