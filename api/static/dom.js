// Tiny DOM + formatting helpers.

/** h("div", {class: "x", onclick: fn, dataset: {a: 1}}, "text", child, [more]) */
export function h(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "dataset") Object.assign(e.dataset, v);
    else if (k === "style" && typeof v === "object") Object.assign(e.style, v);
    else if (k.startsWith("on") && typeof v === "function") e.addEventListener(k.slice(2), v);
    else if (k === "value") e.value = v;
    else if (v === true) e.setAttribute(k, "");
    else e.setAttribute(k, String(v));
  }
  append(e, children);
  return e;
}

/** Replace `e`'s children (null/false/undefined skipped, arrays flattened, strings as text). */
export function fill(e, ...children) {
  e.replaceChildren();
  append(e, children);
  return e;
}

function append(e, children) {
  for (const c of children) {
    if (c === undefined || c === null || c === false) continue;
    if (Array.isArray(c)) append(e, c);
    else if (c instanceof Node) e.appendChild(c);
    else e.appendChild(document.createTextNode(String(c)));
  }
}

export function fmt(v, digits = 3) {
  if (v === null || v === undefined || v === "") return "—";
  if (typeof v === "number") {
    if (!Number.isFinite(v)) return String(v);
    if (Number.isInteger(v)) return String(v);
    return v.toFixed(digits);
  }
  return String(v);
}

export function relTime(iso) {
  if (!iso) return "—";
  const t = Date.parse(iso);
  if (!Number.isFinite(t)) return String(iso);
  const s = Math.round((Date.now() - t) / 1000);
  if (s < 5) return "just now";
  if (s < 60) return `${s} s ago`;
  if (s < 3600) return `${Math.floor(s / 60)} min ago`;
  if (s < 86400) return `${Math.floor(s / 3600)} h ago`;
  return new Date(t).toLocaleString();
}

export function statusBadge(status, extra = {}) {
  const s = status || "unknown";
  return h("span", { class: `badge status-${s}`, ...extra }, s);
}

export function progressBar(used, budget, attrs = {}) {
  const frac = budget ? Math.max(0, Math.min(1, (used || 0) / budget)) : 0;
  return h(
    "div",
    { class: "progress", role: "progressbar", "aria-valuemin": 0, "aria-valuemax": budget || 0, "aria-valuenow": used || 0, ...attrs },
    h("div", { class: "progress-fill", style: { width: `${(frac * 100).toFixed(1)}%` } }),
  );
}

export function setProgress(bar, used, budget) {
  const frac = budget ? Math.max(0, Math.min(1, (used || 0) / budget)) : 0;
  bar.setAttribute("aria-valuemax", String(budget || 0));
  bar.setAttribute("aria-valuenow", String(used || 0));
  bar.firstChild.style.width = `${(frac * 100).toFixed(1)}%`;
}

/** Seconds for people: "45 s", "12 min", "2 h 05 min". */
export function duration(s) {
  if (!Number.isFinite(s) || s < 0) return "–";
  if (s < 90) return `${Math.round(s)} s`;
  const m = s / 60;
  if (m < 90) return `${Math.round(m)} min`;
  return `${Math.floor(m / 60)} h ${String(Math.round(m % 60)).padStart(2, "0")} min`;
}

/** Elapsed time of a run and, while it runs, its ETA from the evaluations' pace: "elapsed 3 min · ETA ~5 min".
 *  ``run``: created_at, updated_at, status and (optional) history; the clock starts at the first "running". */
export function runTiming(run, used, budget) {
  if (!run || !run.created_at) return "";
  const started = ((run.history || []).find((e) => e.status === "running") || {}).at || run.created_at;
  const t0 = Date.parse(started);
  const terminal = ["completed", "failed", "cancelled"].includes(run.status);
  const t1 = terminal && run.updated_at ? Date.parse(run.updated_at) : Date.now();
  if (!Number.isFinite(t0) || !Number.isFinite(t1)) return "";
  const elapsed = Math.max(0, (t1 - t0) / 1000);
  if (terminal) return `took ${duration(elapsed)}`;
  if (run.status !== "running") return "";
  const eta = used > 0 && budget > used ? ` · ETA ~${duration((elapsed / used) * (budget - used))}` : "";
  return `elapsed ${duration(elapsed)}${eta}`;
}

export function message(kind, text) {
  return h("div", { class: `msg msg-${kind}`, role: kind === "error" ? "alert" : "status" }, text);
}

/** A dismissable message at the top of the page (kind: "error" | "info" | "ok"); returns it. */
export function notify(kind, text, { timeout = kind === "error" ? 0 : 5000, id } = {}) {
  const box = document.getElementById("global-messages");
  if (!box) return null;
  if (id) {
    const old = box.querySelector(`[data-key="${CSS.escape(id)}"]`);
    if (old) old.remove();
  }
  const m = h(
    "div",
    { class: `msg msg-${kind}`, role: kind === "error" ? "alert" : "status", dataset: id ? { key: id } : {} },
    h("span", { class: "msg-text" }, text),
    h("button", { type: "button", class: "msg-close", "aria-label": "dismiss", onclick: () => m.remove() }, "×"),
  );
  box.appendChild(m);
  if (timeout) setTimeout(() => m.remove(), timeout);
  return m;
}
