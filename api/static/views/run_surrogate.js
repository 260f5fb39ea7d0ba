// Run page surrogate scatter: each candidate's surrogate prediction against its real reward,
// selected candidates filled and audited ones as rings, coloured by generation.

import { drawChart, seqColor } from "../charts.js";
import { fmt, h } from "../dom.js";
import { realByCandidate } from "./run_data.js";
import { figure } from "./run_curves.js";

export function surrogatePanel(onChange) {
  const scatterSel = h(
    "select",
    { id: "scatter-x", "aria-label": "surrogate value" },
    h("option", { value: "surrogate_reward" }, "inherited reward r̂"),
    h("option", { value: "score" }, "score (r̂ + e)"),
  );
  const scatter = figure("surrogate-scatter", "Surrogate prediction vs real reward", "selected candidates (filled) and audited ones (rings), coloured by generation");
  scatter.fig.querySelector("figcaption").append(h("label", { class: "small" }, "x: ", scatterSel));
  scatterSel.addEventListener("change", onChange);

  function render(state) {
    const key = scatterSel.value;
    const other = key === "score" ? "surrogate_reward" : "score";
    const pred = (r) => (typeof r[key] === "number" ? r[key] : typeof r[other] === "number" ? r[other] : null);
    const byCand = realByCandidate(state);
    const pts = [];
    const seen = new Set();
    for (const s of state.surrogateRows) {
      const rr = byCand.get(s.candidate_id);
      const p = pred(s);
      if (!rr || rr.status !== "ok" || typeof rr.real_reward !== "number" || p === null) continue;
      seen.add(rr.candidate_id);
      pts.push({ gen: s.generation, x: p, y: rr.real_reward, audit: rr.kind === "audit" && !s.selected, title: `cand ${s.candidate_id} (gen ${s.generation}${rr.eval_id != null ? ", eval " + rr.eval_id : ""}): predicted ${fmt(p)}, real ${fmt(rr.real_reward)}` });
    }
    for (const rr of [...state.realRows, ...state.auditRows]) {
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
  }

  return { fig: scatter.fig, render };
}
