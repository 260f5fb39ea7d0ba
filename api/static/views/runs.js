// Runs list: filters, live table (SSE /api/events, polling fallback), pick runs to compare, cancel.

import { ACTIVE, RUN_STATUSES, algorithms, api, debounced, describeError, liveStream, qs } from "../api.js";
import { fmt, h, notify, progressBar, relTime, runTiming, statusBadge } from "../dom.js";

const PAGE = 50;
const state = { task: "", algorithm: "", status: "", offset: 0, selected: new Set() };

export function liveBadge(id) {
  return h("span", { id, class: "live live-connecting", title: "live updates" }, "connecting");
}

export function setLive(el, s) {
  if (!el) return;
  el.className = `live live-${s}`;
  el.textContent = { live: "live", connecting: "connecting…", polling: "polling every 3 s", closed: "not live" }[s] || s;
  el.dataset.state = s;
}

// two clicks to cancel; the "armed" state survives the row being re-rendered by a live update
const armedUntil = new Map();

export function cancelButton(run, after) {
  const b = h("button", { type: "button", class: "btn-cancel danger", "data-run-id": run.run_id, title: "stop this run" }, "Cancel");
  const show = () => {
    const armed = (armedUntil.get(run.run_id) || 0) > Date.now();
    b.textContent = armed ? "Confirm cancel" : "Cancel";
    b.classList.toggle("armed", armed);
  };
  show();
  b.addEventListener("click", async (ev) => {
    ev.stopPropagation();
    if ((armedUntil.get(run.run_id) || 0) <= Date.now()) {
      armedUntil.set(run.run_id, Date.now() + 4000);
      show();
      setTimeout(() => {
        if (b.isConnected) show();
      }, 4050);
      return;
    }
    armedUntil.delete(run.run_id);
    b.disabled = true;
    b.textContent = "Cancelling…";
    try {
      const r = await api(`/api/runs/${encodeURIComponent(run.run_id)}/cancel`, { method: "POST" });
      notify("info", `Run ${run.run_id}: ${r && r.status ? r.status : "cancelling"}.`, { id: "cancel-" + run.run_id });
    } catch (err) {
      notify("error", describeError(err), { id: "cancel-" + run.run_id });
      b.disabled = false;
      show();
    }
    if (after) after();
  });
  return b;
}

export function runsView(root, params) {
  for (const k of ["task", "algorithm", "status"]) if (params.has(k)) state[k] = params.get(k) || "";

  const live = liveBadge("runs-live");
  const sel = (id, label, values) =>
    h(
      "label",
      { class: "filter" },
      label + " ",
      h("select", { id, "data-filter": id.replace("filter-", "") }, h("option", { value: "" }, "all"), values.map((v) => h("option", { value: v }, v))),
    );
  const fTask = sel("filter-task", "task", []);
  const fAlgo = sel("filter-algorithm", "algorithm", []); // options: GET /api/algorithms (below)
  const fStatus = sel("filter-status", "status", RUN_STATUSES);
  const compareBtn = h("button", { type: "button", id: "compare-selected", disabled: true }, "Compare selected (0)");
  const clearSel = h("button", { type: "button", id: "clear-selection", class: "link-btn" }, "clear");
  const err = h("div", { id: "runs-error", class: "error-box", hidden: true });
  const tbody = h("tbody", { id: "runs-body" });
  const allBox = h("input", { type: "checkbox", id: "select-all", title: "select all shown", "aria-label": "select all shown" });
  const table = h(
    "table",
    { id: "runs-table", class: "data", "data-testid": "runs-table" },
    h(
      "thead",
      {},
      h(
        "tr",
        {},
        h("th", {}, allBox),
        ["run id", "task", "algorithm", "seed", "status", "evals used / budget", "best reward", "updated", ""].map((t) => h("th", {}, t)),
      ),
    ),
    tbody,
  );
  const info = h("span", { id: "runs-count", class: "muted" });
  const prev = h("button", { type: "button", id: "runs-prev" }, "‹ newer");
  const next = h("button", { type: "button", id: "runs-next" }, "older ›");

  root.append(
    h("div", { class: "view-head" }, h("h1", {}, "Runs"), live, h("a", { href: "#/launch", class: "btn primary", id: "runs-launch" }, "Launch a run")),
    h("div", { class: "toolbar" }, fTask, fAlgo, fStatus, h("span", { class: "spacer" }), compareBtn, clearSel),
    err,
    h("div", { class: "table-wrap" }, table),
    h("div", { class: "pager" }, prev, info, next),
  );

  const selects = { task: fTask.querySelector("select"), algorithm: fAlgo.querySelector("select"), status: fStatus.querySelector("select") };
  selects.algorithm.value = state.algorithm;
  selects.status.value = state.status;

  let runs = [];
  let total = 0;
  let disposed = false;

  const updateCompare = () => {
    const n = state.selected.size;
    compareBtn.textContent = `Compare selected (${n})`;
    compareBtn.disabled = n === 0;
    allBox.checked = runs.length > 0 && runs.every((r) => state.selected.has(r.run_id));
  };

  const row = (r) => {
    const box = h("input", { type: "checkbox", class: "pick", "data-run-id": r.run_id, "aria-label": `select ${r.run_id}` });
    box.checked = state.selected.has(r.run_id);
    box.addEventListener("change", () => {
      if (box.checked) state.selected.add(r.run_id);
      else state.selected.delete(r.run_id);
      updateCompare();
    });
    const used = r.evals_used ?? 0;
    const budget = r.budget ?? 0;
    return h(
      "tr",
      { "data-run-id": r.run_id, "data-status": r.status, class: r.status === "failed" ? "row-failed" : "" },
      h("td", {}, box),
      h("td", {}, h("a", { href: `#/runs/${encodeURIComponent(r.run_id)}`, class: "run-link" }, r.run_id), r.managed === false && r.writer_live ? h("span", { class: "tag", title: "driven by another process (aiea run, a Ray job)" }, "external") : null),
      h("td", {}, r.task),
      h("td", {}, r.algorithm),
      h("td", { class: "num" }, fmt(r.seed)),
      h(
        "td",
        {},
        statusBadge(r.status, { "data-testid": "run-status-badge" }),
        r.error ? h("div", { class: "error-text small", title: r.error }, r.error.length > 80 ? r.error.slice(0, 80) + "…" : r.error) : null,
      ),
      h("td", { class: "evals" }, progressBar(used, budget), h("span", { class: "evals-text num" }, `${used} / ${budget}`),
        h("div", { class: "muted small run-timing" }, runTiming(r, used, budget))),
      h("td", { class: "num" }, fmt(r.best_reward)),
      h("td", { title: r.updated_at || "", class: "updated", "data-at": r.updated_at || "" }, relTime(r.updated_at)),
      h("td", {}, r.managed && ACTIVE.has(r.status) ? cancelButton(r, () => schedule(200)) : null),
    );
  };

  const render = () => {
    tbody.replaceChildren(
      ...(runs.length
        ? runs.map(row)
        : [h("tr", { class: "empty" }, h("td", { colspan: 10 }, "No runs yet. ", h("a", { href: "#/launch" }, "Launch one.")))]),
    );
    const from = total ? state.offset + 1 : 0;
    info.textContent = `${from}–${state.offset + runs.length} of ${total} runs`;
    prev.disabled = state.offset === 0;
    next.disabled = state.offset + runs.length >= total;
    updateCompare();
  };

  const refresh = async () => {
    try {
      const res = await api(
        "/api/runs" + qs({ task: state.task, algorithm: state.algorithm, status: state.status, limit: PAGE, offset: state.offset }),
      );
      if (disposed) return;
      runs = (res && res.runs) || [];
      total = res && res.total != null ? res.total : runs.length;
      err.hidden = true;
      render();
    } catch (e) {
      if (disposed) return;
      err.hidden = false;
      err.textContent = describeError(e);
    }
  };
  const schedule = debounced(refresh, 300, 1500);

  for (const [k, s] of Object.entries(selects)) {
    s.addEventListener("change", () => {
      state[k] = s.value;
      state.offset = 0;
      schedule(0);
    });
  }
  prev.addEventListener("click", () => {
    state.offset = Math.max(0, state.offset - PAGE);
    schedule(0);
  });
  next.addEventListener("click", () => {
    state.offset += PAGE;
    schedule(0);
  });
  allBox.addEventListener("change", () => {
    for (const r of runs) {
      if (allBox.checked) state.selected.add(r.run_id);
      else state.selected.delete(r.run_id);
    }
    render();
  });
  clearSel.addEventListener("click", () => {
    state.selected.clear();
    render();
  });
  compareBtn.addEventListener("click", () => {
    window.location.hash = `#/compare?ids=${[...state.selected].map(encodeURIComponent).join(",")}`;
  });

  algorithms()
    .then((list) => {
      if (disposed) return;
      const s = selects.algorithm;
      for (const a of list || []) s.appendChild(h("option", { value: a.name, title: a.summary }, a.name));
      s.value = state.algorithm;
    })
    .catch(() => {});
  api("/api/tasks")
    .then((tasks) => {
      if (disposed) return;
      const s = selects.task;
      for (const t of tasks || []) s.appendChild(h("option", { value: t.id }, t.id));
      s.value = state.task;
    })
    .catch(() => {});

  const stream = liveStream(
    "/api/events",
    {
      run: (d) => {
        // patch the row at once, then refetch (new runs, filters, order)
        if (d && d.run_id) {
          const i = runs.findIndex((r) => r.run_id === d.run_id);
          if (i >= 0 && typeof d.status === "string") {
            runs[i] = { ...runs[i], ...d };
            const old = tbody.querySelector(`tr[data-run-id="${CSS.escape(d.run_id)}"]`);
            if (old) old.replaceWith(row(runs[i]));
          }
        }
        schedule();
      },
    },
    { poll: () => schedule(0), onState: (s) => setLive(live, s) },
  );
  const clock = setInterval(() => {
    for (const td of tbody.querySelectorAll("td.updated")) td.textContent = relTime(td.dataset.at);
  }, 5000);

  refresh();
  return () => {
    disposed = true;
    stream.close();
    schedule.stop();
    clearInterval(clock);
  };
}
