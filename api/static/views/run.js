// Run page: header, curves, surrogate accuracy, best robot + animation, evaluations table; live over SSE.

import { ACTIVE, TERMINAL, allEvaluations, api, debounced, describeError, liveStream, qs } from "../api.js";
import { drawChart, seqColor } from "../charts.js";
import { fill, fmt, h, notify, progressBar, relTime, setProgress, statusBadge } from "../dom.js";
import { RobotPlayer, VOXEL_COLORS, VOXEL_NAMES, voxelGrid } from "../robot.js";
import { cancelButton, liveBadge, setLive } from "./runs.js";

const SORTABLE = new Set(["eval_id", "candidate_id", "generation", "real_reward", "surrogate_reward", "score"]);
const COLUMNS = [
  ["eval_id", "eval"],
  ["candidate_id", "cand."],
  ["generation", "gen"],
  ["kind", "kind"],
  ["origin", "origin"],
  ["body", "body"],
  ["status", "status"],
  ["real_reward", "real reward"],
  ["surrogate_reward", "surrogate r̂"],
  ["error_estimate", "error e"],
  ["score", "score"],
  ["selected", "selected"],
  ["ppo_timesteps", "PPO steps"],
  ["wall_s", "wall s"],
  ["worker", "worker"],
];

function figure(id, title, note) {
  const body = h("div", { id, class: "chart-box", "data-testid": id });
  return { fig: h("figure", { class: "panel" }, h("figcaption", {}, h("h3", {}, title), note ? h("p", { class: "muted small" }, note) : null), body), body };
}

/** best-so-far over real rows sorted by eval id: [{x: n, y: best, raw, row}] */
export function bestSoFar(realRows) {
  const rows = realRows.filter((r) => r.kind === "real" || r.kind === undefined).slice().sort((a, b) => (a.eval_id ?? 0) - (b.eval_id ?? 0));
  let best = null;
  return rows.map((r, i) => {
    if (r.status === "ok" && typeof r.real_reward === "number" && (best === null || r.real_reward > best)) best = r.real_reward;
    return { x: i + 1, y: best, raw: r.status === "ok" ? r.real_reward : null, row: r };
  });
}

export function runView(root, runId) {
  const enc = encodeURIComponent(runId);
  let disposed = false;

  // ------------------------------------------------------------------ header
  const live = liveBadge("run-live");
  const statusEl = h("span", { id: "run-status", "data-testid": "run-status", class: "badge" }, "…");
  const bar = progressBar(0, 0, { id: "run-progress" });
  const evalsEl = h("span", { id: "run-evals", class: "num", "data-testid": "run-evals" }, "– / –");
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
      h("div", { class: "stat" }, h("label", {}, "real evaluations"), h("div", { class: "stat-evals" }, bar, evalsEl)),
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

  // ------------------------------------------------------------------ charts
  const best = figure("best-curve", "Best so far vs real evaluations", "grey dots: each real evaluation's reward");
  const gen = figure("generation-curve", "Per generation vs real evaluations used", "best so far, mean and max real reward of the generation");
  const scatterSel = h(
    "select",
    { id: "scatter-x", "aria-label": "surrogate value" },
    h("option", { value: "surrogate_reward" }, "inherited reward r̂"),
    h("option", { value: "score" }, "score (r̂ + e)"),
  );
  const scatter = figure("surrogate-scatter", "Surrogate prediction vs real reward", "selected candidates (filled) and audited ones (rings), coloured by generation");
  scatter.fig.querySelector("figcaption").append(h("label", { class: "small" }, "x: ", scatterSel));
  const tau = figure("tau-chart", "Kendall τ per generation", "surrogate score vs real reward over each generation's selected candidates (null if < 3 pairs)");
  const tauTable = h("table", { id: "tau-table", class: "data small" });
  tau.fig.append(tauTable);
  root.append(h("section", { class: "charts" }, best.fig, gen.fig, scatter.fig, tau.fig));

  // ------------------------------------------------------------------ robot
  const canvas = h("canvas", { id: "robot-canvas", "data-testid": "robot-canvas", width: 640, height: 280 });
  const playBtn = h("button", { type: "button", id: "robot-play", "aria-pressed": "false" }, "Play");
  const stepEl = h("span", { "data-testid": "frame-step", id: "frame-step", class: "num" }, "–");
  const scrub = h("input", { type: "range", id: "robot-scrub", min: 0, max: 0, value: 0, disabled: true, "aria-label": "frame" });
  const speed = h(
    "select",
    { id: "robot-speed", "aria-label": "speed" },
    h("option", { value: "15" }, "0.5×"),
    h("option", { value: "30", selected: true }, "1×"),
    h("option", { value: "60" }, "2×"),
  );
  const robotLabel = h("span", { id: "robot-label", class: "muted" }, "");
  const showBest = h("button", { type: "button", id: "robot-show-best", hidden: true }, "Show best");
  const robotMsg = h("div", { id: "robot-message", class: "muted small" });
  const bestBody = h("div", { id: "best-body", class: "best-body" }, h("span", { class: "muted" }, "no real evaluation yet"));
  const bestInfo = h("div", { id: "best-info", class: "small" });
  const legend = h(
    "div",
    { class: "voxel-legend small" },
    [1, 2, 3, 4, 5].map((v) => h("span", {}, h("i", { style: { background: VOXEL_COLORS[v] } }), VOXEL_NAMES[v])),
  );
  root.append(
    h(
      "section",
      { class: "panel robot", id: "robot-section" },
      h("div", { class: "robot-best" }, h("h3", {}, "Best robot"), bestBody, bestInfo, legend),
      h(
        "div",
        { class: "robot-anim" },
        h("h3", {}, "Walking in its world ", robotLabel),
        canvas,
        h("div", { class: "controls" }, playBtn, h("span", {}, "step ", stepEl), scrub, speed, showBest),
        robotMsg,
      ),
    ),
  );
  const player = new RobotPlayer(canvas, { stepEl, playBtn, scrub });
  player.clear("waiting for the first real evaluation");
  speed.addEventListener("change", () => (player.fps = Number(speed.value)));

  // ------------------------------------------------------------------ evaluations table
  const kindSel = h(
    "select",
    { id: "eval-kind" },
    h("option", { value: "" }, "all kinds"),
    ["real", "surrogate", "audit"].map((k) => h("option", { value: k }, k)),
  );
  const genSel = h("select", { id: "eval-generation" }, h("option", { value: "" }, "all generations"));
  const sizeSel = h("select", { id: "eval-page-size" }, [10, 25, 50, 100].map((n) => h("option", { value: n, selected: n === 25 }, `${n} / page`)));
  const thead = h("thead");
  const tbody = h("tbody", { id: "evals-body" });
  const table = h("table", { id: "evals-table", class: "data evals", "data-testid": "evals-table" }, thead, tbody);
  const prev = h("button", { type: "button", id: "evals-prev" }, "‹ prev");
  const next = h("button", { type: "button", id: "evals-next" }, "next ›");
  const pageInfo = h("span", { id: "evals-page", class: "muted" });
  const tableError = h("div", { id: "evals-error", class: "error-box", hidden: true });
  const failedBox = h("div", { id: "failed-evals", class: "error-box", hidden: true });
  root.append(
    h(
      "section",
      { class: "panel", id: "evaluations" },
      h("div", { class: "toolbar" }, h("h3", {}, "Evaluations"), kindSel, genSel, sizeSel, h("span", { class: "spacer" }), h("a", { href: `/api/runs/${enc}/archive.parquet`, id: "run-download", download: "" }, "download archive (.parquet)")),
      failedBox,
      tableError,
      h("div", { class: "table-wrap" }, table),
      h("div", { class: "pager" }, prev, pageInfo, next),
    ),
  );
  const tstate = { kind: "", generation: "", sort: "eval_id", order: "asc", offset: 0, limit: 25 };

  // ------------------------------------------------------------------ data
  let run = null;
  let gens = [];
  let realRows = [];
  let auditRows = [];
  let surrogateRows = [];
  let surrogateFor = -1; // generation count the surrogate rows were fetched at
  let bestRecord = null;
  let design = { evalId: null, auto: true };
  let frameReq = 0;
  let stream = null;
  let finished = false;

  const realByCandidate = () => {
    const m = new Map();
    for (const r of [...auditRows, ...realRows]) if (r.candidate_id != null) m.set(r.candidate_id, r);
    return m;
  };

  function applyStatus(s) {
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
  }

  function renderHeader() {
    if (!run) return;
    applyStatus(run);
    gensEl.textContent = fmt(run.generations ?? gens.length);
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
      run.managed && ACTIVE.has(run.status) ? cancelButton(run, () => schedule(200)) : null,
      ["failed", "cancelled"].includes(run.status) || (run.status === "running" && run.writer_live === false)
        ? h("button", { type: "button", id: "run-resume", onclick: resume }, "Resume")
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

  async function resume() {
    try {
      const r = await api(`/api/runs/${enc}/resume`, { method: "POST" });
      notify("info", `Run ${runId}: ${r && r.status ? r.status : "resumed"}.`, { id: "resume" });
      finished = false;
      openStream();
      schedule(200);
    } catch (err) {
      notify("error", describeError(err), { id: "resume" });
    }
  }

  function renderCharts() {
    const curve = bestSoFar(realRows);
    drawChart(best.body, {
      xLabel: "real evaluations",
      yLabel: "reward",
      xInteger: true,
      xDomain: curve.length ? [0.5, curve.length + 0.5] : undefined,
      ariaLabel: "best so far vs real evaluations",
      series: [
        {
          name: "each evaluation",
          type: "scatter",
          color: "#9ca3af",
          radius: 3,
          points: curve.map((p) => ({ x: p.x, y: p.raw, title: `eval ${p.row.eval_id} (gen ${p.row.generation}): ${fmt(p.raw)}` })),
        },
        {
          name: "best so far",
          type: "step",
          color: "#2563eb",
          width: 2.5,
          testid: "best-curve-line",
          points: curve.map((p) => ({ x: p.x, y: p.y })),
        },
      ],
    });
    best.body.dataset.points = String(curve.length);

    const gpts = (key) => gens.map((g) => ({ x: g.evals_used, y: g[key], title: `gen ${g.generation}: ${key} ${fmt(g[key])}` }));
    drawChart(gen.body, {
      xLabel: "real evaluations used",
      yLabel: "reward",
      xInteger: true,
      series: [
        { name: "best so far", type: "line", color: "#2563eb", markers: true, points: gpts("best_reward") },
        { name: "mean real (generation)", type: "line", color: "#16a34a", markers: true, dash: "5 3", points: gpts("mean_real") },
        { name: "max real (generation)", type: "line", color: "#f59e0b", markers: true, dash: "2 3", width: 1.5, points: gpts("max_real") },
      ],
    });
    gen.body.dataset.points = String(gens.length);

    // surrogate vs real
    const key = scatterSel.value;
    const other = key === "score" ? "surrogate_reward" : "score";
    const pred = (r) => (typeof r[key] === "number" ? r[key] : typeof r[other] === "number" ? r[other] : null);
    const byCand = realByCandidate();
    const pts = [];
    const seen = new Set();
    for (const s of surrogateRows) {
      const rr = byCand.get(s.candidate_id);
      const p = pred(s);
      if (!rr || rr.status !== "ok" || typeof rr.real_reward !== "number" || p === null) continue;
      seen.add(rr.candidate_id);
      pts.push({ gen: s.generation, x: p, y: rr.real_reward, audit: rr.kind === "audit" && !s.selected, title: `cand ${s.candidate_id} (gen ${s.generation}${rr.eval_id != null ? ", eval " + rr.eval_id : ""}): predicted ${fmt(p)}, real ${fmt(rr.real_reward)}` });
    }
    for (const rr of [...realRows, ...auditRows]) {
      // real rows that carry their own surrogate values (a server-side join)
      const p = pred(rr);
      if (seen.has(rr.candidate_id) || p === null || rr.status !== "ok" || typeof rr.real_reward !== "number") continue;
      pts.push({ gen: rr.generation, x: p, y: rr.real_reward, audit: rr.kind === "audit", title: `eval ${rr.eval_id} (gen ${rr.generation}): predicted ${fmt(p)}, real ${fmt(rr.real_reward)}` });
    }
    const gvals = [...new Set(pts.map((p) => p.gen))].sort((a, b) => a - b);
    const g0 = gvals[0] ?? 0;
    const g1 = gvals[gvals.length - 1] ?? 1;
    const color = (g) => seqColor(g1 === g0 ? 0.5 : (g - g0) / (g1 - g0));
    const series = [];
    for (const g of gvals) {
      const mine = pts.filter((p) => p.gen === g);
      const sel = mine.filter((p) => !p.audit);
      const aud = mine.filter((p) => p.audit);
      if (sel.length) series.push({ name: `gen ${g}`, type: "scatter", color: color(g), points: sel.map((p) => ({ ...p, color: color(g) })) });
      if (aud.length) series.push({ name: sel.length ? "" : `gen ${g} (audit)`, legend: !sel.length, type: "scatter", hollow: true, color: color(g), points: aud });
    }
    if (series.length > 12) {
      // too many generations for a legend: keep the ends
      series.forEach((s, i) => {
        if (i > 0 && i < series.length - 1) s.legend = false;
      });
    }
    drawChart(scatter.body, {
      xLabel: key === "score" ? "surrogate score" : "inherited reward r̂",
      yLabel: "real reward",
      diagonal: true,
      empty: "no candidate with both a surrogate value and a real reward yet",
      series,
    });
    scatter.body.dataset.points = String(pts.length);

    const taus = gens.filter((g) => g.generation > 0 || g.tau != null);
    drawChart(tau.body, {
      height: 200,
      xLabel: "generation",
      yLabel: "τ",
      xInteger: true,
      yDomain: [-1, 1],
      // say why there is none: the server's tau_note of the latest generation (e.g. fewer than 3 selected per generation)
      empty: (() => {
        const last = [...gens].reverse().find((g) => g.tau_note);
        return last ? `no τ: ${last.tau_note}` : "no generation with τ yet";
      })(),
      series: [
        {
          name: "Kendall τ",
          type: "bar",
          color: "#7c3aed",
          points: taus.filter((g) => typeof g.tau === "number").map((g) => ({ x: g.generation, y: g.tau, color: g.tau >= 0 ? "#7c3aed" : "#dc2626", title: `gen ${g.generation}: τ = ${fmt(g.tau)}` })),
        },
      ],
    });
    tauTable.replaceChildren(
      h("thead", {}, h("tr", {}, ["gen", "evals used", "candidates", "selected", "real", "mean real", "τ"].map((t) => h("th", {}, t)))),
      h(
        "tbody",
        {},
        gens.length > 100 ? h("tr", {}, h("td", { colspan: 7, class: "muted" }, `… ${gens.length - 100} earlier generations not shown`)) : null,
        gens.slice(-100).map((g) =>
          h(
            "tr",
            { "data-generation": g.generation },
            h("td", { class: "num" }, fmt(g.generation)),
            h("td", { class: "num" }, `${fmt(g.evals_used)} / ${fmt(g.budget)}`),
            h("td", { class: "num" }, fmt(g.n_candidates)),
            h("td", { class: "num" }, fmt(g.n_selected)),
            h("td", { class: "num" }, fmt(g.n_real)),
            h("td", { class: "num" }, fmt(g.mean_real)),
            h("td", { class: "num", title: g.tau_note || "" }, g.tau == null ? "—" : fmt(g.tau)),
          ),
        ),
      ),
    );
  }

  function renderFailed() {
    const failed = [...realRows, ...auditRows].filter((r) => r.status === "failed");
    failedBox.hidden = !failed.length;
    failedBox.replaceChildren(
      h("b", {}, `${failed.length} failed evaluation${failed.length === 1 ? "" : "s"}:`),
      h("ul", {}, failed.slice(0, 20).map((r) => h("li", {}, `eval ${r.eval_id} (gen ${r.generation}, ${r.kind}): `, h("code", {}, r.error || "no message")))),
    );
  }

  async function loadBest() {
    if (!run || run.best_eval_id == null) return;
    if (bestRecord && bestRecord.eval_id === run.best_eval_id) return;
    try {
      const b = await api(`/api/runs/${enc}/best`);
      if (disposed) return;
      bestRecord = b;
      bestBody.replaceChildren(voxelGrid(b.body, 120, `best: eval ${b.eval_id}`));
      bestBody.dataset.evalId = String(b.eval_id);
      bestInfo.replaceChildren(
        h("div", {}, `eval ${b.eval_id} · generation ${b.generation}`),
        h("div", {}, "real reward ", h("b", {}, fmt(b.real_reward))),
        h("div", { class: "muted" }, `${fmt(b.actuators)} actuators · a* ${fmt(b.steps)} steps`),
      );
      if (design.auto) loadDesign(b.eval_id, "best", true);
    } catch (err) {
      if (err.status === 404) return; // none yet
      bestInfo.textContent = describeError(err);
    }
  }

  async function loadDesign(evalId, label, auto = false) {
    design = { evalId, auto };
    showBest.hidden = auto;
    const req = ++frameReq;
    robotLabel.textContent = `— eval ${evalId}${label ? " (" + label + ")" : ""}`;
    robotMsg.textContent = "simulating the design's a* …";
    robotMsg.className = "muted small";
    try {
      const data = await api(`/api/runs/${enc}/designs/${encodeURIComponent(evalId)}/frames?every=4`);
      if (disposed || req !== frameReq) return;
      player.load(data);
      robotMsg.textContent = `${data.frames.length} frames, every ${data.every} steps of ${data.steps}; the camera follows the robot's centre of mass.`;
    } catch (err) {
      if (disposed || req !== frameReq) return;
      player.clear("no animation");
      robotMsg.textContent = describeError(err);
      robotMsg.className = "error-text small";
    }
  }
  showBest.addEventListener("click", () => {
    if (!bestRecord) return;
    loadDesign(bestRecord.eval_id, "best", true);
    for (const tr of tbody.querySelectorAll("tr[data-eval-id]")) tr.classList.toggle("playing", tr.dataset.evalId === String(bestRecord.eval_id) && tr.dataset.kind !== "surrogate");
  });

  // evaluations table ---------------------------------------------------------
  function renderHead() {
    thead.replaceChildren(
      h(
        "tr",
        {},
        COLUMNS.map(([k, label]) => {
          const sortable = SORTABLE.has(k);
          const on = tstate.sort === k;
          const th = h(
            "th",
            {
              "data-sort": sortable ? k : null,
              class: sortable ? "sortable" + (on ? " sorted" : "") : "",
              "aria-sort": on ? (tstate.order === "asc" ? "ascending" : "descending") : null,
              title: sortable ? "click to sort" : null,
            },
            label,
            on ? (tstate.order === "asc" ? " ▲" : " ▼") : "",
          );
          if (sortable)
            th.addEventListener("click", () => {
              if (tstate.sort === k) tstate.order = tstate.order === "asc" ? "desc" : "asc";
              else {
                tstate.sort = k;
                tstate.order = k.includes("reward") || k === "score" ? "desc" : "asc";
              }
              tstate.offset = 0;
              renderHead();
              refreshTable();
            });
          return th;
        }),
      ),
    );
  }

  function cell(r, k) {
    const v = r[k];
    if (k === "body") return h("td", { class: "body-cell" }, Array.isArray(v) ? voxelGrid(v, 30) : "—");
    if (k === "status")
      return h(
        "td",
        {},
        h("span", { class: `badge eval-${v}` }, v || "—"),
        v === "failed" && r.error ? h("div", { class: "error-text small", title: r.error }, r.error.length > 60 ? r.error.slice(0, 60) + "…" : r.error) : null,
      );
    if (k === "selected") return h("td", {}, v === true ? "✓" : v === false ? "·" : "—");
    if (k === "worker") return h("td", { class: "small muted", title: v || "" }, v ? String(v).slice(0, 18) : "—");
    return h("td", { class: typeof v === "number" ? "num" : "" }, fmt(v, k === "wall_s" ? 2 : 3));
  }

  function playable(r) {
    if (r.kind !== "surrogate") return r.eval_id != null && r.status === "ok" ? r.eval_id : null;
    const rr = realByCandidate().get(r.candidate_id);
    return rr && rr.eval_id != null && rr.status === "ok" ? rr.eval_id : null;
  }

  async function refreshTable() {
    try {
      const res = await api(
        `/api/runs/${enc}/evaluations` +
          qs({ kind: tstate.kind, generation: tstate.generation, offset: tstate.offset, limit: tstate.limit, sort: tstate.sort, order: tstate.order }),
      );
      if (disposed) return;
      tableError.hidden = true;
      const items = (res && res.items) || [];
      const total = res && res.total != null ? res.total : items.length;
      tbody.replaceChildren(
        ...(items.length
          ? items.map((r) => {
              const target = playable(r);
              const tr = h(
                "tr",
                {
                  "data-eval-id": r.eval_id ?? "",
                  "data-candidate-id": r.candidate_id ?? "",
                  "data-kind": r.kind,
                  class: [target != null ? "clickable" : "", r.status === "failed" ? "row-failed" : "", design.evalId != null && target === design.evalId ? "playing" : ""].join(" ").trim(),
                  title: target != null ? `click to animate eval ${target}` : r.kind === "surrogate" ? "not trained: nothing to animate" : "",
                },
                COLUMNS.map(([k]) => cell(r, k)),
              );
              if (target != null) {
                tr.tabIndex = 0;
                tr.addEventListener("keydown", (ev) => {
                  if (ev.key === "Enter" || ev.key === " ") {
                    ev.preventDefault();
                    tr.click();
                  }
                });
                tr.addEventListener("click", () => {
                  loadDesign(target, bestRecord && bestRecord.eval_id === target ? "best" : "clicked row", false);
                  for (const o of tbody.querySelectorAll("tr.playing")) o.classList.remove("playing");
                  tr.classList.add("playing");
                  canvas.scrollIntoView({ block: "nearest", behavior: "smooth" });
                });
              }
              return tr;
            })
          : [h("tr", { class: "empty" }, h("td", { colspan: COLUMNS.length }, "no evaluations match"))]),
      );
      pageInfo.textContent = total ? `${tstate.offset + 1}–${tstate.offset + items.length} of ${total}` : "0 rows";
      prev.disabled = tstate.offset === 0;
      next.disabled = tstate.offset + items.length >= total;
    } catch (err) {
      if (disposed) return;
      tableError.hidden = false;
      tableError.textContent = describeError(err);
    }
  }
  renderHead();
  kindSel.addEventListener("change", () => {
    tstate.kind = kindSel.value;
    tstate.offset = 0;
    refreshTable();
  });
  genSel.addEventListener("change", () => {
    tstate.generation = genSel.value;
    tstate.offset = 0;
    refreshTable();
  });
  sizeSel.addEventListener("change", () => {
    tstate.limit = Number(sizeSel.value);
    tstate.offset = 0;
    refreshTable();
  });
  prev.addEventListener("click", () => {
    tstate.offset = Math.max(0, tstate.offset - tstate.limit);
    refreshTable();
  });
  next.addEventListener("click", () => {
    tstate.offset += tstate.limit;
    refreshTable();
  });
  scatterSel.addEventListener("change", renderCharts);

  function updateGenOptions() {
    const maxGen = Math.max(-1, ...gens.map((g) => g.generation), ...realRows.map((r) => r.generation ?? -1));
    const have = genSel.options.length - 1;
    for (let g = have; g <= maxGen; g++) genSel.appendChild(h("option", { value: g }, `generation ${g}`));
  }

  // refresh all ---------------------------------------------------------------
  async function refreshAll() {
    const errors = [];
    const grab = (p, what) =>
      p.catch((err) => {
        errors.push(`${what}: ${describeError(err)}`);
        return undefined;
      });
    const [detail, g, real, audit] = await Promise.all([
      grab(api(`/api/runs/${enc}`), "run"),
      grab(api(`/api/runs/${enc}/generations`), "generations"),
      grab(allEvaluations(runId, "real"), "real evaluations"),
      grab(allEvaluations(runId, "audit"), "audit evaluations"),
    ]);
    if (disposed) return;
    if (detail) run = detail;
    if (Array.isArray(g)) gens = g.slice().sort((a, b) => a.generation - b.generation);
    if (real) realRows = real;
    if (audit) auditRows = audit;
    const terminal = run && TERMINAL.has(run.status);
    if (gens.length !== surrogateFor || terminal) {
      const s = await grab(allEvaluations(runId, "surrogate"), "surrogate evaluations");
      if (disposed) return;
      if (s) {
        surrogateRows = s;
        surrogateFor = gens.length;
      }
    }
    if (errors.length) {
      fetchError.hidden = false;
      fetchError.replaceChildren(h("b", {}, "Could not load everything: "), errors.join(" · "));
      if (!run && errors[0].includes("(404")) {
        fetchError.replaceChildren(h("b", {}, `No run ${runId}. `), h("a", { href: "#/" }, "Back to the runs list."));
      }
    } else fetchError.hidden = true;
    renderHeader();
    renderCharts();
    renderFailed();
    updateGenOptions();
    await Promise.all([loadBest(), refreshTable()]);
    if (run && TERMINAL.has(run.status)) finish();
    else if (run) openStream();
  }
  const schedule = debounced(refreshAll, 400, 2000);

  function finish() {
    finished = true;
    if (stream) {
      stream.close();
      stream = null;
    }
    setLive(live, "closed");
    live.textContent = `run ${run ? run.status : "finished"}`;
  }

  function openStream() {
    if (stream || disposed || finished) return;
    stream = liveStream(
      `/api/runs/${enc}/events`,
      {
        status: (d) => {
          applyStatus(d);
          if (d && TERMINAL.has(d.status)) {
            // the server ends the stream once everything was sent; fetch the final state once
            if (stream) {
              stream.close();
              stream = null;
            }
            schedule(0);
          } else if (run && d && d.status !== run.status) schedule();
        },
        evaluation: () => schedule(),
        generation: () => schedule(),
        // the server's `error` event: the run's folder is damaged; say why and stop following it
        damaged: (d) => {
          stream = null;
          finished = true;
          setLive(live, "closed");
          live.textContent = (d && d.detail) || "the run's data cannot be read";
        },
      },
      {
        poll: () => schedule(0),
        onState: (s) => {
          if (s !== "closed") setLive(live, s);
          if (s === "live") schedule(); // (re)connected: catch up on anything missed meanwhile
        },
      },
    );
  }

  refreshAll();
  return () => {
    disposed = true;
    schedule.stop();
    if (stream) stream.close();
    player.destroy();
  };
}
