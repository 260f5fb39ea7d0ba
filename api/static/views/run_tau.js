// Run page τ panel: Kendall τ of the surrogate's score against the real reward per generation
// (the server's value and, where there is none, its reason), with the generations table.

import { drawChart } from "../charts.js";
import { fmt, h } from "../dom.js";
import { figure } from "./run_curves.js";

export function tauPanel() {
  const tau = figure("tau-chart", "Kendall τ per generation", "surrogate score vs real reward over each generation's selected candidates (null if < 3 pairs)");
  const tauTable = h("table", { id: "tau-table", class: "data small" });
  tau.fig.append(tauTable);

  function render(state) {
    const gens = state.gens;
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

  return { fig: tau.fig, render };
}
