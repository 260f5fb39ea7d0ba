// Run page curves: best so far (the server's best_so_far, one value per real evaluation) with each
// evaluation's reward, and per generation (best so far, mean and max real reward).

import { drawChart } from "../charts.js";
import { fmt, h } from "../dom.js";

/** A chart panel: its figure (caption, note) and the box the chart is drawn in. */
export function figure(id, title, note) {
  const body = h("div", { id, class: "chart-box", "data-testid": id });
  return { fig: h("figure", { class: "panel" }, h("figcaption", {}, h("h3", {}, title), note ? h("p", { class: "muted small" }, note) : null), body), body };
}

export function curvesPanel() {
  const best = figure("best-curve", "Best so far vs real evaluations", "grey dots: each real evaluation's reward");
  const gen = figure("generation-curve", "Per generation vs real evaluations used", "best so far, mean and max real reward of the generation");

  function render(state) {
    // the dots: real rows in eval-id order, the n-th at x = n, as the curve's n-th value
    const rows = state.realRows.filter((r) => r.kind === "real" || r.kind === undefined).slice().sort((a, b) => (a.eval_id ?? 0) - (b.eval_id ?? 0));
    const curve = (state.run && state.run.best_so_far) || [];
    const n = Math.max(rows.length, curve.length);
    drawChart(best.body, {
      xLabel: "real evaluations",
      yLabel: "reward",
      xInteger: true,
      xDomain: n ? [0.5, n + 0.5] : undefined,
      ariaLabel: "best so far vs real evaluations",
      series: [
        {
          name: "each evaluation",
          type: "scatter",
          color: "#9ca3af",
          radius: 3,
          points: rows.map((r, i) => {
            const raw = r.status === "ok" ? r.real_reward : null;
            return { x: i + 1, y: raw, title: `eval ${r.eval_id} (gen ${r.generation}): ${fmt(raw)}` };
          }),
        },
        {
          name: "best so far",
          type: "step",
          color: "#2563eb",
          width: 2.5,
          testid: "best-curve-line",
          points: curve.map((y, i) => ({ x: i + 1, y })),
        },
      ],
    });
    best.body.dataset.points = String(curve.length);

    const gens = state.gens;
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
  }

  return { figs: [best.fig, gen.fig], render };
}
