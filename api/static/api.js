// REST + SSE helpers for the dashboard (docs/api-contract.md). No dependencies.

const TOKEN_KEY = "aiea_token";

export const RUN_STATUSES = ["pending", "running", "completed", "failed", "cancelled"];
export const TERMINAL = new Set(["completed", "failed", "cancelled"]);
export const ACTIVE = new Set(["pending", "running", "cancelling"]);

export function getToken() {
  try {
    return localStorage.getItem(TOKEN_KEY) || "";
  } catch {
    return "";
  }
}

export function setToken(token) {
  try {
    if (token) localStorage.setItem(TOKEN_KEY, token);
    else localStorage.removeItem(TOKEN_KEY);
  } catch {
    /* storage disabled: the token lives only for this page */
  }
  window.dispatchEvent(new CustomEvent("aiea-token", { detail: token }));
}

/** Take `?token=` from the page URL (before or inside the hash) once, keep it, strip it from the address bar. */
export function captureTokenFromUrl() {
  const url = new URL(window.location.href);
  let token = url.searchParams.get("token");
  let changed = false;
  if (token !== null) {
    url.searchParams.delete("token");
    changed = true;
  }
  const hash = url.hash || "";
  const q = hash.indexOf("?");
  if (q >= 0) {
    const hp = new URLSearchParams(hash.slice(q + 1));
    if (hp.has("token")) {
      if (token === null) token = hp.get("token");
      hp.delete("token");
      const rest = hp.toString();
      url.hash = hash.slice(0, q) + (rest ? "?" + rest : "");
      changed = true;
    }
  }
  if (token) setToken(token);
  if (changed) window.history.replaceState(null, "", url.pathname + url.search + url.hash);
}

export class ApiError extends Error {
  constructor(status, detail, message) {
    super(message);
    this.status = status;
    this.detail = detail;
  }
}

function detailText(detail) {
  if (detail == null) return "";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail
      .map((d) => {
        const loc = Array.isArray(d.loc) ? d.loc.filter((p) => p !== "body").join(".") : "";
        return (loc ? loc + ": " : "") + (d.msg || JSON.stringify(d));
      })
      .join("; ");
  }
  return JSON.stringify(detail);
}

/** A clear one-line message for an error thrown by `api()` (or any other). */
export function describeError(err) {
  if (err instanceof ApiError) {
    if (err.status === 401) {
      return (
        "Not authorised (401): the server rejected the API token. Paste the token that `aiea serve` " +
        "printed into the token field at the top of the page" +
        (err.detail ? ` (server: ${detailText(err.detail)})` : ".")
      );
    }
    return err.message;
  }
  if (err && err.name === "AbortError") return "request cancelled";
  return `Network error: ${err && err.message ? err.message : err} (is the coordinator running?)`;
}

/** fetch JSON; POSTs carry the Bearer token. Throws ApiError for non-2xx. */
// The algorithm registry (GET /api/algorithms: name, label, summary, uses_surrogate,
// audit_scores, variants, colour), fetched once per page load.
let algorithmList = null;
export function algorithms() {
  if (!algorithmList) {
    algorithmList = api("/api/algorithms").catch((err) => {
      algorithmList = null; // a later view asks again
      throw err;
    });
  }
  return algorithmList;
}

export async function api(path, { method = "GET", body, signal } = {}) {
  const headers = { Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (method !== "GET") {
    const token = getToken();
    if (token) headers.Authorization = `Bearer ${token}`;
  }
  const res = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    signal,
    cache: "no-store",
  });
  const text = await res.text();
  let data = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = text;
    }
  }
  if (!res.ok) {
    const detail = data && typeof data === "object" ? data.detail : data;
    const msg = `${method} ${path.split("?")[0]} failed (${res.status}${res.statusText ? " " + res.statusText : ""})` +
      (detail ? `: ${detailText(detail)}` : "");
    throw new ApiError(res.status, detail, msg);
  }
  return data;
}

export function qs(params) {
  const p = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) {
    if (v !== undefined && v !== null && v !== "") p.set(k, String(v));
  }
  const s = p.toString();
  return s ? "?" + s : "";
}

/** Every row of a run's evaluations of one kind (pages of 1000). */
export async function allEvaluations(runId, kind, { signal, max = 20000 } = {}) {
  const out = [];
  for (let offset = 0; offset < max; offset += 1000) {
    const page = await api(
      `/api/runs/${encodeURIComponent(runId)}/evaluations` +
        qs({ kind, offset, limit: 1000, sort: kind === "surrogate" ? "candidate_id" : "eval_id", order: "asc" }),
      { signal },
    );
    const items = (page && page.items) || [];
    out.push(...items);
    if (items.length < 1000 || out.length >= (page.total ?? 0)) break;
  }
  return out;
}

/**
 * A trailing debounce that never runs two refreshes at once: schedule() within `wait` ms
 * coalesces, a schedule() during a run queues exactly one more run. `maxWait` bounds the delay
 * under a steady stream of events.
 */
export function debounced(fn, wait = 400, maxWait = 2000) {
  let timer = null;
  let first = 0;
  let running = false;
  let again = false;
  let stopped = false;
  const run = async () => {
    timer = null;
    first = 0;
    if (stopped) return;
    if (running) {
      again = true;
      return;
    }
    running = true;
    try {
      await fn();
    } finally {
      running = false;
      if (again && !stopped) {
        again = false;
        schedule();
      }
    }
  };
  const schedule = (delay = wait) => {
    if (stopped) return;
    const now = Date.now();
    if (!first) first = now;
    if (timer) clearTimeout(timer);
    const d = Math.max(0, Math.min(delay, maxWait - (now - first)));
    timer = setTimeout(run, d);
  };
  schedule.stop = () => {
    stopped = true;
    if (timer) clearTimeout(timer);
  };
  return schedule;
}

/**
 * An EventSource with a polling fallback. `handlers` maps event names to callbacks (parsed JSON).
 * The browser reconnects a dropped stream by itself, sending Last-Event-ID; if it gives up
 * (readyState CLOSED) we open a new one after `retryMs` with `?last_event_id=` of the last event
 * seen. While the stream is not open, `poll()` runs every `pollMs`. `onState(state)` gets
 * "live" | "connecting" | "polling" | "closed". Returns { close(), lastEventId }.
 */
export function liveStream(url, handlers, { poll, pollMs = 3000, retryMs = 10000, onState } = {}) {
  let es = null;
  let closed = false;
  let timer = null;
  let retry = null;
  let lastEventId = null;
  const setState = (s) => onState && onState(s);
  const startPolling = () => {
    if (timer || closed || !poll) return;
    timer = setInterval(() => {
      if (!es || es.readyState !== EventSource.OPEN) poll();
    }, pollMs);
  };
  const stopPolling = () => {
    if (timer) clearInterval(timer);
    timer = null;
  };
  const connect = () => {
    retry = null;
    if (closed) return;
    let u = url;
    if (lastEventId !== null) u += (u.includes("?") ? "&" : "?") + "last_event_id=" + encodeURIComponent(lastEventId);
    es = new EventSource(u);
    setState("connecting");
    es.onopen = () => {
      setState("live");
      stopPolling();
    };
    es.onerror = (ev) => {
      if (closed) return;
      if (ev instanceof MessageEvent && ev.data) {
        // the server's own `error` event (a damaged run): final, do not reconnect
        closed = true;
        es.close();
        stopPolling();
        setState("closed");
        let detail = ev.data;
        try {
          detail = JSON.parse(ev.data).detail;
        } catch {
          /* plain text */
        }
        if (handlers.damaged) handlers.damaged({ detail }, ev);
        return;
      }
      if (es.readyState === EventSource.CLOSED) {
        setState("polling");
        if (!retry) retry = setTimeout(connect, retryMs);
      } else {
        setState("connecting");
      }
      startPolling();
    };
    for (const [name, fn] of Object.entries(handlers)) {
      es.addEventListener(name, (ev) => {
        if (ev.lastEventId) lastEventId = ev.lastEventId;
        let data = null;
        try {
          data = ev.data ? JSON.parse(ev.data) : null;
        } catch {
          data = ev.data;
        }
        fn(data, ev);
      });
    }
  };
  if (typeof EventSource === "undefined") {
    setState("polling");
    startPolling();
  } else {
    connect();
  }
  return {
    get lastEventId() {
      return lastEventId;
    },
    close() {
      closed = true;
      stopPolling();
      if (retry) clearTimeout(retry);
      if (es) es.close();
      setState("closed");
    },
  };
}
