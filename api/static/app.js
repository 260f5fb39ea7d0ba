// Dashboard entry: token handling, header (token field, reports, health) and the hash router.
//   #/                      runs list
//   #/runs/<id>             run page
//   #/compare?ids=a,b,c     compare view
//   #/launch                launch form

import { api, captureTokenFromUrl, describeError, getToken, setToken } from "./api.js";
import { h } from "./dom.js";
import { compareView } from "./views/compare.js";
import { launchView } from "./views/launch.js";
import { runView } from "./views/run.js";
import { runsView } from "./views/runs.js";

captureTokenFromUrl();

// ----------------------------------------------------------------------------- header

function showTokenState() {
  const state = document.getElementById("token-state");
  const input = document.getElementById("token-input");
  const t = getToken();
  state.textContent = t ? "token saved" : "no token (needed to launch or cancel)";
  state.className = t ? "ok-text" : "muted";
  input.placeholder = t ? "•••••• (saved)" : "paste token";
}

function setupToken() {
  const form = document.getElementById("token-form");
  const input = document.getElementById("token-input");
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const v = input.value.trim();
    if (v) setToken(v);
    input.value = "";
    showTokenState();
  });
  document.getElementById("token-clear").addEventListener("click", () => {
    setToken("");
    showTokenState();
  });
  window.addEventListener("aiea-token", showTokenState);
  window.addEventListener("storage", showTokenState);
  showTokenState();
}

async function loadReports() {
  const list = document.getElementById("reports-list");
  try {
    const reports = (await api("/api/reports")) || [];
    list.replaceChildren(
      ...(reports.length
        ? reports.map((r) =>
            h(
              "li",
              {},
              h(
                "a",
                { href: r.url || `/reports/${encodeURIComponent(r.name)}/report.md`, target: "_blank", rel: "noopener", class: "report-link" },
                r.name,
              ),
              r.updated_at ? h("span", { class: "muted small" }, " " + new Date(r.updated_at).toLocaleString()) : null,
            ),
          )
        : [h("li", { class: "muted" }, "no study reports yet")]),
    );
    document.querySelector("#reports-menu > summary").textContent = `Reports (${reports.length})`;
  } catch (err) {
    list.replaceChildren(h("li", { class: "error-text" }, describeError(err)));
  }
}

async function loadHealth() {
  const el = document.getElementById("health");
  try {
    const hl = await api("/api/health");
    el.textContent = `${hl.status === "ok" ? "●" : "○"} ${hl.active_runs ?? 0} active run${hl.active_runs === 1 ? "" : "s"}`;
    el.title = `${hl.version ?? "?"} · archive ${hl.archive ?? "?"}`;
    el.className = hl.status === "ok" ? "ok-text" : "error-text";
  } catch (err) {
    el.textContent = "○ coordinator unreachable";
    el.className = "error-text";
    el.title = describeError(err);
  }
}

// ----------------------------------------------------------------------------- router

let cleanup = null;

function parseHash() {
  const raw = window.location.hash.replace(/^#/, "") || "/";
  const q = raw.indexOf("?");
  const path = q >= 0 ? raw.slice(0, q) : raw;
  const params = new URLSearchParams(q >= 0 ? raw.slice(q + 1) : "");
  return { path: path || "/", params };
}

function route() {
  if (cleanup) {
    try {
      cleanup();
    } catch (err) {
      console.warn("view cleanup failed", err);
    }
    cleanup = null;
  }
  const { path, params } = parseHash();
  const main = document.getElementById("view");
  main.replaceChildren();
  let name = "notfound";
  let m;
  if (path === "/" || path === "/runs") {
    name = "runs";
    cleanup = runsView(main, params);
  } else if ((m = path.match(/^\/runs\/(.+)$/))) {
    name = "run";
    cleanup = runView(main, decodeURIComponent(m[1]), params);
  } else if (path === "/compare") {
    name = "compare";
    cleanup = compareView(main, params);
  } else if (path === "/launch") {
    name = "launch";
    cleanup = launchView(main, params);
  } else {
    main.append(h("h2", {}, "Not found"), h("p", {}, "No such page: ", h("code", {}, path), ". ", h("a", { href: "#/" }, "Runs")));
  }
  main.dataset.view = name;
  document.body.dataset.view = name;
  for (const a of document.querySelectorAll("#nav > a")) {
    const on = a.id === `nav-${name}` || (name === "run" && a.id === "nav-runs");
    a.classList.toggle("active", on);
    if (on) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
  window.scrollTo(0, 0);
}

setupToken();
loadReports();
loadHealth();
setInterval(loadHealth, 5000);
window.addEventListener("aiea-runs-changed", () => setTimeout(loadHealth, 300)); // a run ended or started: recount now
document.getElementById("reports-menu").addEventListener("toggle", (ev) => {
  if (ev.target.open) loadReports();
});
window.addEventListener("hashchange", route);
route();
