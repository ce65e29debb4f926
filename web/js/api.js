// Small client for the gaitid JSON API (same origin, browser session cookie).

const PLAIN = {
  unauthorized: "You are not signed in (or your session ended). Please sign in again.",
  not_found: "That item does not exist or is not in your lab.",
  payload_too_large: "The file is larger than the server accepts.",
  not_ready: "The results are not ready yet.",
  internal_error: "Something went wrong on the server. Please try again; if it persists, tell your administrator.",
};

export class ApiError extends Error {
  constructor(status, code, detail) {
    super(plainMessage(code, detail, status));
    this.status = status;
    this.code = code;
    this.detail = detail;
  }
}

/** A message a clinician can read, from the API's {"error": code, "detail": message}. */
export function plainMessage(code, detail, status) {
  if (typeof detail === "string" && detail && code !== "internal_error") return detail;
  if (PLAIN[code]) return PLAIN[code];
  if (status === 0) return "The server cannot be reached. Check your connection.";
  return `The request failed (${code || "HTTP " + status}).`;
}

function toLogin() {
  const next = encodeURIComponent(location.pathname + location.search);
  location.assign(`/ui/login?next=${next}`);
}

/** fetch JSON; `json` is sent as the body; 401 sends the browser to the login page. */
export async function api(path, { method = "GET", json, body, redirect401 = true } = {}) {
  const opts = { method, credentials: "same-origin", headers: { Accept: "application/json" } };
  if (json !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(json);
  } else if (body !== undefined) {
    opts.body = body;
  }
  let res;
  try {
    res = await fetch(path, opts);
  } catch (e) {
    throw new ApiError(0, "network", null);
  }
  if (res.status === 401 && redirect401) toLogin();
  if (res.status === 204) return null;
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  if (!res.ok) throw new ApiError(res.status, data && data.error, data && data.detail);
  return data;
}

/** POST a FormData with upload progress (XMLHttpRequest: fetch has no upload progress). */
export function upload(path, form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", path);
    xhr.responseType = "text";
    xhr.setRequestHeader("Accept", "application/json");
    xhr.upload.onprogress = (ev) => { if (ev.lengthComputable) onProgress(ev.loaded / ev.total); };
    xhr.onerror = () => reject(new ApiError(0, "network", null));
    xhr.onload = () => {
      let data = null;
      try { data = xhr.responseText ? JSON.parse(xhr.responseText) : null; } catch { data = null; }
      if (xhr.status === 401) toLogin();
      if (xhr.status >= 200 && xhr.status < 300) { onProgress(1); resolve(data); }
      else reject(new ApiError(xhr.status, data && data.error, data && data.detail));
    };
    xhr.send(form);
  });
}

/** Poll a job until done/failed; `onUpdate(job)` after every read. Resolves with the final job. */
export async function waitJob(jobId, onUpdate, { intervalMs = 700, timeoutMs = 600000 } = {}) {
  const t0 = Date.now();
  for (;;) {
    const job = await api(`/api/v1/jobs/${jobId}`);
    if (onUpdate) onUpdate(job);
    if (job.status === "done" || job.status === "failed") return job;
    if (Date.now() - t0 > timeoutMs) throw new Error("The job is taking unusually long; check the dashboard later.");
    await new Promise((r) => setTimeout(r, intervalMs));
  }
}

export function qs(name) { return new URLSearchParams(location.search).get(name); }

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

export function showError(target, err) {
  const box = typeof target === "string" ? document.getElementById(target) : target;
  box.textContent = err ? (err.message || String(err)) : "";
}

/** Header: nav links, the signed-in user and a sign-out button. */
export async function header(current) {
  const links = [["/ui/", "Dashboard", "dashboard"], ["/ui/upload", "Upload", "upload"], ["/ui/compare", "Compare", "compare"]];
  const nav = el("nav", { "aria-label": "Main" }, ...links.map(([href, text, key]) =>
    el("a", { href, text, "aria-current": key === current ? "page" : null })));
  const who = el("div", { class: "who" });
  const top = el("header", { class: "top" }, el("span", { class: "brand", text: "gaitid" }), nav, who);
  document.body.prepend(el("a", { class: "skip", href: "#main", text: "Skip to content" }), top);
  try {
    const me = await api("/api/v1/auth/me");
    who.append(el("span", { text: `${me.email} · ${me.lab_name}` }),
      el("button", { type: "button", text: "Sign out", onclick: async () => {
        try { await api("/api/v1/auth/logout", { method: "POST" }); } finally { location.assign("/ui/login"); }
      } }));
    return me;
  } catch (e) {
    return null;
  }
}
