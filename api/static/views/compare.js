// Compare view: best-so-far vs real evaluations of several runs; mean ± s.d. band per task+algorithm group.

import { ACTIVE, algorithms, api, debounced, describeError, liveStream } from "../api.js";
import { algoColor, drawChart } from "../charts.js";
import { fmt, h, statusBadge } from "../dom.js";
import { compareStats } from "./compare_stats.js";
import { liveBadge, setLive } from "./runs.js";

/** Mean and s.d. over runs at each x = 1..max (runs that reached x). */
export function aggregate(curves) {
  const n = Math.max(0, ...curves.map((c) => c.length));
  const out = [];
  for (let i = 0; i < n; i++) {
    const ys = curves.map((c) => (i < c.length ? c[i].y : null)).filter((v) => typeof v === "number");
    if (!ys.length) {
      out.push({ x: i + 1, y: null, lo: null, hi: null, n: 0 });
      continue;
    }
    const mean = ys.reduce((a, b) => a + b, 0) / ys.length;
    const sd = ys.length > 1 ? Math.sqrt(ys.reduce((a, b) => a + (b - mean) ** 2, 0) / (ys.length - 1)) : 0;
    out.push({ x: i + 1, y: mean, lo: mean - sd, hi: mean + sd, n: ys.length });
  }
  return out;
}

export function compareView(root, params) {
  const ids = (params.get("ids") || "")
    .split(",")
    .map((s) => decodeURIComponent(s.trim()))
    .filter(Boolean);
  let disposed = false;
  const live = liveBadge("compare-live");
  const chartBox = h("div", { id: "compare-chart", class: "chart-box", "data-testid": "compare-chart" });
  const err = h("div", { id: "compare-error", class: "error-box", hidden: true });
  const table = h("table", { id: "compare-table", class: "data" });
  const statsBox = h("div", { id: "compare-stats-box" });
  const picker = h("div", { id: "compare-picker", class: "picker" });
  root.append(
    h("div", { class: "view-head" }, h("a", { href: "#/", class: "back" }, "‹ runs"), h("h1", {}, "Compare runs"), live),
    err,
    h(
      "figure",
      { class: "panel wide" },
      h(
        "figcaption",
        {},
        h("h3", {}, "Best so far vs real evaluations"),
        h("p", { class: "muted small" }, "runs sharing task and algorithm: mean ± 1 s.d. over seeds (band); otherwise one line per run. Colour = algorithm."),
      ),
      chartBox,
    ),
    h("section", { class: "panel" }, h("h3", {}, "Final reward by task and algorithm"), statsBox),
    h("section", { class: "panel" }, h("h3", {}, "Runs"), h("div", { class: "table-wrap" }, table)),
    h("details", { class: "panel", open: ids.length ? null : true }, h("summary", {}, "Choose runs"), picker),
  );

  async function renderPicker() {
    try {
      const res = await api("/api/runs?limit=1000");
      if (disposed) return;
      const chosen = new Set(ids);
      const boxes = (res.runs || []).map((r) => {
        const b = h("input", { type: "checkbox", value: r.run_id, class: "pick" });
        b.checked = chosen.has(r.run_id);
        return h("label", { class: "pick-row" }, b, ` ${r.run_id} `, h("span", { class: "muted small" }, `${r.task} · ${r.algorithm} · seed ${r.seed} · ${r.status}`));
      });
      const go = h("button", { type: "button", id: "compare-go", class: "primary" }, "Compare");
      go.addEventListener("click", () => {
        const sel = [...picker.querySelectorAll("input.pick:checked")].map((b) => encodeURIComponent(b.value));
        window.location.hash = `#/compare?ids=${sel.join(",")}`;
      });
      picker.replaceChildren(...(boxes.length ? boxes : [h("p", { class: "muted" }, "no runs")]), h("div", {}, go));
    } catch (e) {
      picker.textContent = describeError(e);
    }
  }
  renderPicker();

  if (!ids.length) {
    chartBox.append(h("p", { class: "muted" }, "No runs chosen: tick some below, or pick them in the runs list."));
    setLive(live, "closed");
    return () => {
      disposed = true;
    };
  }

  let anyActive = false;
  async function refresh() {
    const registry = await algorithms().catch(() => []); // colours; without them the charts still draw
    const results = await Promise.all(
      ids.map(async (id) => {
        try {
          const run = await api(`/api/runs/${encodeURIComponent(id)}`);
          return { id, run, curve: (run.best_so_far || []).map((y, i) => ({ x: i + 1, y })) };
        } catch (e) {
          return { id, error: describeError(e) };
        }
      }),
    );
    if (disposed) return;
    const bad = results.filter((r) => r.error);
    err.hidden = !bad.length;
    err.textContent = bad.map((r) => `${r.id}: ${r.error}`).join(" · ");
    const ok = results.filter((r) => !r.error);
    anyActive = ok.some((r) => ACTIVE.has(r.run.status));

    // groups by task + algorithm
    const groups = new Map();
    for (const r of ok) {
      const k = `${r.run.task}|${r.run.algorithm}`;
      if (!groups.has(k)) groups.set(k, []);
      groups.get(k).push(r);
    }
    const tasks = new Set(ok.map((r) => r.run.task));
    const algoIdx = new Map();
    const series = [];
    for (const [k, members] of groups) {
      const [task, algorithm] = k.split("|");
      if (!algoIdx.has(algorithm)) algoIdx.set(algorithm, algoIdx.size);
      const color = algoColor(algorithm, algoIdx.get(algorithm), registry);
      const tag = tasks.size > 1 ? ` · ${task}` : "";
      const dash = tasks.size > 1 ? ["", "6 3", "2 3", "8 3 2 3"][[...tasks].indexOf(task) % 4] : undefined;
      if (members.length > 1) {
        const agg = aggregate(members.map((m) => m.curve));
        series.push({
          name: `${algorithm}${tag} (mean ± s.d., ${members.length} runs)`,
          type: "line",
          color,
          dash,
          width: 2.5,
          band: agg.filter((a) => a.n > 0).map((a) => ({ x: a.x, lo: a.lo, hi: a.hi })),
          points: agg.map((a) => ({ x: a.x, y: a.y })),
          testid: "compare-series",
        });
      } else {
        const m = members[0];
        series.push({
          name: `${algorithm}${tag} (${m.id})`,
          type: "step",
          color,
          dash,
          width: 2,
          points: m.curve.map((p) => ({ x: p.x, y: p.y })),
          testid: "compare-series",
        });
      }
    }
    const longest = Math.max(0, ...ok.map((r) => r.curve.length));
    drawChart(chartBox, {
      height: 340,
      width: 760,
      xLabel: "real evaluations",
      yLabel: "best reward so far",
      xInteger: true,
      xDomain: longest ? [0.5, longest + 0.5] : undefined,
      series,
    });
    chartBox.dataset.series = String(series.length);

    statsBox.replaceChildren(compareStats(ok));
    table.replaceChildren(
      h("thead", {}, h("tr", {}, ["run", "task", "algorithm", "seed", "status", "evals", "best reward"].map((t) => h("th", {}, t)))),
      h(
        "tbody",
        {},
        results.map((r) =>
          r.error
            ? h("tr", { class: "row-failed" }, h("td", {}, r.id), h("td", { colspan: 6, class: "error-text" }, r.error))
            : h(
                "tr",
                { "data-run-id": r.id },
                h("td", {}, h("a", { href: `#/runs/${encodeURIComponent(r.id)}` }, r.id)),
                h("td", {}, r.run.task),
                h("td", {}, h("span", { class: "swatch", style: { background: algoColor(r.run.algorithm, algoIdx.get(r.run.algorithm) || 0, registry) } }), " ", r.run.algorithm),
                h("td", { class: "num" }, fmt(r.run.seed)),
                h("td", {}, statusBadge(r.run.status)),
                h("td", { class: "num" }, `${fmt(r.run.evals_used)} / ${fmt(r.run.budget)}`),
                h("td", { class: "num" }, fmt(r.run.best_reward)),
              ),
        ),
      ),
    );
  }
  const schedule = debounced(refresh, 500, 3000);
  const wanted = new Set(ids);
  const stream = liveStream(
    "/api/events",
    {
      run: (d) => {
        if (!d || !d.run_id || wanted.has(d.run_id)) schedule();
      },
    },
    {
      poll: () => {
        if (anyActive) schedule(0);
      },
      onState: (s) => setLive(live, s),
    },
  );
  refresh();
  return () => {
    disposed = true;
    stream.close();
    schedule.stop();
  };
}
