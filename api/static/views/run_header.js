// Run page header: status, progress, best reward, generations, actions, errors, config and history.

import { ACTIVE, api, describeError } from "../api.js";
import { fill, fmt, h, notify, progressBar, relTime, runTiming, setProgress, statusBadge } from "../dom.js";
import { cancelButton } from "./runs.js";

/** Build the header into ``root``; ``hooks.schedule(ms)`` refreshes the page, ``hooks.resumed()`` follows the run again. */
export function runHeader(root, runId, live, hooks) {
  const enc = encodeURIComponent(runId);
  const statusEl = h("span", { id: "run-status", "data-testid": "run-status", class: "badge" }, "…");
  const bar = progressBar(0, 0, { id: "run-progress" });
  const evalsEl = h("span", { id: "run-evals", class: "num", "data-testid": "run-evals" }, "– / –");
  const timingEl = h("div", { id: "run-timing", class: "muted small" });
  let lastRun = null;
  const bestEl = h("span", { id: "run-best", class: "num" }, "—");
  const gensEl = h("span", { id: "run-generations", class: "num" }, "—");
  const metaEl = h("span", { id: "run-meta", class: "muted" });
  const actions = h("span", { id: "run-actions", class: "actions" });
  const runError = h("div", { id: "run-error", class: "error-box", hidden: true, role: "alert" });
  const fetchError = h("div", { id: "run-fetch-error", class: "error-box", hidden: true, role: "alert" });
  const configEl = h("div", { id: "run-config" });
  const historyEl = h("ol", { id: "run-history", class: "history" });
  const summaryEl = h("pre", { id: "run-summary", class: "small" });

  root.append(
    h("div", { class: "view-head" }, h("a", { href: "#/", class: "back" }, "‹ runs"), h("h1", { id: "run-title" }, runId), statusEl, live),
    h(
      "section",
      { class: "run-header panel", id: "run-header" },
      h("div", { class: "stat" }, h("label", {}, "real evaluations"), h("div", { class: "stat-evals" }, bar, evalsEl), timingEl),
      h("div", { class: "stat" }, h("label", {}, "best reward"), bestEl),
      h("div", { class: "stat" }, h("label", {}, "generations"), gensEl),
      h("div", { class: "stat grow" }, h("label", {}, "run"), metaEl),
      actions,
    ),
    runError,
    fetchError,
    h(
      "details",
      { class: "panel", id: "run-config-box" },
      h("summary", {}, "Configuration, history and summary"),
      h("div", { class: "config-grid" }, configEl, h("div", {}, h("h4", {}, "status history"), historyEl), h("div", {}, h("h4", {}, "summary"), summaryEl)),
    ),
  );

  /** Status, evaluations and best reward from the run detail or a live ``status`` event. */
  function applyStatus(s, run) {
    if (!s) return;
    if (s.status) {
      statusEl.textContent = s.status;
      statusEl.className = `badge status-${s.status}`;
      statusEl.dataset.status = s.status;
    }
    const used = s.evals_used ?? (run && run.evals_used) ?? 0;
    const budget = s.budget ?? (run && run.budget) ?? 0;
    evalsEl.textContent = `${used} / ${budget}`;
    evalsEl.dataset.used = String(used);
    setProgress(bar, used, budget);
    if ("best_reward" in s) bestEl.textContent = fmt(s.best_reward);
    if (run) lastRun = run;
    const shown = lastRun ? { ...lastRun, status: s.status || lastRun.status } : null;
    timingEl.textContent = shown ? runTiming(shown, used, budget) : "";
  }

  async function resume() {
    try {
      const r = await api(`/api/runs/${enc}/resume`, { method: "POST" });
      notify("info", `Run ${runId}: ${r && r.status ? r.status : "resumed"}.`, { id: "resume" });
      hooks.resumed();
      hooks.schedule(200);
    } catch (err) {
      notify("error", describeError(err), { id: "resume" });
    }
  }

  function render(state) {
    const run = state.run;
    if (!run) return;
    applyStatus(run, run);
    gensEl.textContent = fmt(run.generations ?? state.gens.length);
    fill(metaEl,
      h("b", {}, run.task), " · ", h("b", {}, run.algorithm), ` · seed ${fmt(run.seed)}`,
      run.created_at ? ` · created ${relTime(run.created_at)}` : "",
      run.updated_at ? ` · updated ${relTime(run.updated_at)}` : "",
      run.managed === false && run.writer_live ? h("span", { class: "tag", title: "driven by another process (aiea run, a Ray job): it cannot be cancelled here" }, "external") : null,
      run.writer_live ? h("span", { class: "tag ok" }, "writer live") : null,
    );
    if (run.error) {
      runError.hidden = false;
      runError.replaceChildren(h("b", {}, `Run ${run.status === "failed" ? "failed" : "error"}: `), h("pre", { class: "inline-pre" }, run.error));
    } else runError.hidden = true;

    fill(actions,
      run.managed && ACTIVE.has(run.status) ? cancelButton(run, () => hooks.schedule(200)) : null,
      ["failed", "cancelled"].includes(run.status) || (run.status === "running" && run.writer_live === false)
        ? h("button", { type: "button", id: "run-resume", onclick: resume }, "Resume")
        : null,
      run.best_reward != null
        ? h("a", { href: `/api/runs/${enc}/export`, class: "btn", id: "run-export", download: "",
            title: "body.json, actions.npy, a plain SB3 policy.zip (PPO.load), its VecNormalize statistics, a GIF and run_in_evogym.py (as `aiea export`)" },
          "Download best robot")
        : null,
      h("a", { href: `#/compare?ids=${enc}`, class: "btn", id: "run-compare" }, "Compare…"),
    );

    const cfg = run.config || {};
    configEl.replaceChildren(
      h("h4", {}, "config"),
      h("table", { class: "kv small" }, Object.entries(cfg).map(([k, v]) => h("tr", {}, h("th", {}, k), h("td", {}, v === null ? "default" : Array.isArray(v) ? v.join(", ") || "—" : String(v))))),
    );
    historyEl.replaceChildren(
      ...(run.history || []).map((e) => h("li", {}, statusBadge(e.status), " ", new Date(e.at).toLocaleString(), e.error ? h("span", { class: "error-text" }, " " + e.error) : null)),
    );
    summaryEl.textContent = run.summary ? JSON.stringify(run.summary, null, 2) : "—";
  }

  /** What could not be fetched (one line per request), or nothing. */
  function showFetchErrors(errors, run) {
    if (errors.length) {
      fetchError.hidden = false;
      fetchError.replaceChildren(h("b", {}, "Could not load everything: "), errors.join(" · "));
      if (!run && errors[0].includes("(404")) {
        fetchError.replaceChildren(h("b", {}, `No run ${runId}. `), h("a", { href: "#/" }, "Back to the runs list."));
      }
    } else fetchError.hidden = true;
  }

  return { applyStatus, render, showFetchErrors };
}
