// Compare view's statistics: the study report's final-reward table (mean ± s.d. per task and algorithm)
// and a two-sided rank test of each algorithm against a baseline on the same task: Wilcoxon
// signed-rank paired by seed where both have the same seeds (as the report's), else Mann-Whitney U.
// Exact p-values by enumeration (small samples: a handful of seeds); "—" where a test cannot be made.

import { fmt, h } from "../dom.js";

function ranks(values) {
  // average ranks (1-based) of values, ties shared
  const idx = values.map((v, i) => [v, i]).sort((a, b) => a[0] - b[0]);
  const out = new Array(values.length);
  for (let i = 0; i < idx.length; ) {
    let j = i;
    while (j + 1 < idx.length && idx[j + 1][0] === idx[i][0]) j++;
    const r = (i + j) / 2 + 1;
    for (let k = i; k <= j; k++) out[idx[k][1]] = r;
    i = j + 1;
  }
  return out;
}

/** Exact two-sided Wilcoxon signed-rank p of paired differences (zeros dropped); null if none left or n > 20. */
export function signedRankP(diffs) {
  const d = diffs.filter((x) => x !== 0);
  const n = d.length;
  if (!n || n > 20) return null;
  const r = ranks(d.map(Math.abs));
  const total = r.reduce((a, b) => a + b, 0);
  const wPlus = d.reduce((a, x, i) => a + (x > 0 ? r[i] : 0), 0);
  const obs = Math.abs(wPlus - total / 2);
  let extreme = 0;
  for (let mask = 0; mask < 1 << n; mask++) {
    let w = 0;
    for (let i = 0; i < n; i++) if (mask & (1 << i)) w += r[i];
    if (Math.abs(w - total / 2) >= obs - 1e-9) extreme++;
  }
  return extreme / (1 << n);
}

/** Exact two-sided Mann-Whitney U p (ranks of the pooled sample, every split enumerated); null if n1 + n2 > 20. */
export function mannWhitneyP(a, b) {
  const n1 = a.length;
  const n = n1 + b.length;
  if (!n1 || !b.length || n > 20) return null;
  const r = ranks([...a, ...b]);
  const total = r.reduce((x, y) => x + y, 0);
  const mean = (total * n1) / n;
  const obs = Math.abs(r.slice(0, n1).reduce((x, y) => x + y, 0) - mean);
  let extreme = 0;
  let count = 0;
  const pick = (start, left, sum) => {
    if (left === 0) {
      count++;
      if (Math.abs(sum - mean) >= obs - 1e-9) extreme++;
      return;
    }
    for (let i = start; i <= n - left; i++) pick(i + 1, left - 1, sum + r[i]);
  };
  pick(0, n1, 0);
  return extreme / count;
}

const mean = (xs) => xs.reduce((a, b) => a + b, 0) / xs.length;
const sd = (xs) => (xs.length > 1 ? Math.sqrt(xs.reduce((a, x) => a + (x - mean(xs)) ** 2, 0) / (xs.length - 1)) : null);

/** The statistics panel's content for runs [{run}] (their task, algorithm, seed, best_reward, status). */
export function compareStats(runs) {
  const groups = new Map(); // task -> algorithm -> [{seed, final}]
  for (const { run } of runs) {
    if (run.best_reward == null) continue;
    if (!groups.has(run.task)) groups.set(run.task, new Map());
    const byAlg = groups.get(run.task);
    if (!byAlg.has(run.algorithm)) byAlg.set(run.algorithm, []);
    byAlg.get(run.algorithm).push({ seed: run.seed, final: run.best_reward, done: run.status === "completed" });
  }
  const rows = [];
  for (const [task, byAlg] of groups) {
    const algs = [...byAlg.keys()];
    const base = algs.includes("aiea") ? "aiea" : algs[0];
    for (const alg of algs) {
      const g = byAlg.get(alg);
      const finals = g.map((x) => x.final);
      let test = "—";
      let p = null;
      if (alg !== base) {
        const b = byAlg.get(base);
        const seedsA = g.map((x) => x.seed).sort().join(",");
        const seedsB = b.map((x) => x.seed).sort().join(",");
        if (seedsA === seedsB && new Set(g.map((x) => x.seed)).size === g.length && g.length >= 2) {
          const bySeed = new Map(b.map((x) => [x.seed, x.final]));
          p = signedRankP(g.map((x) => x.final - bySeed.get(x.seed)));
          test = `Wilcoxon signed-rank vs ${base}, ${g.length} seed pairs`;
        } else if (g.length >= 2 && b.length >= 2) {
          p = mannWhitneyP(finals, b.map((x) => x.final));
          test = `Mann-Whitney U vs ${base}, ${g.length} + ${b.length} runs`;
        } else test = `vs ${base}: needs ≥ 2 runs each`;
      }
      rows.push({ task, alg, n: g.length, mean: mean(finals), sd: sd(finals), median: [...finals].sort((x, y) => x - y)[Math.floor((finals.length - 1) / 2)],
        partial: g.some((x) => !x.done), test, p, base: alg === base });
    }
  }
  if (!rows.length) return h("p", { class: "muted" }, "no finished evaluations yet");
  return h(
    "div",
    {},
    h("table", { id: "compare-stats", class: "data small" },
      h("thead", {}, h("tr", {}, ["task", "algorithm", "runs", "final best: mean ± s.d.", "median", "rank test", "p"].map((t) => h("th", {}, t)))),
      h("tbody", {}, rows.map((r) =>
        h("tr", { "data-task": r.task, "data-algorithm": r.alg },
          h("td", {}, r.task),
          h("td", {}, r.alg, r.base && rows.filter((x) => x.task === r.task).length > 1 ? h("span", { class: "muted" }, " (baseline)") : null),
          h("td", { class: "num" }, String(r.n), r.partial ? h("span", { class: "muted", title: "some runs are not finished" }, "*") : null),
          h("td", { class: "num" }, `${fmt(r.mean)}${r.sd == null ? "" : ` ± ${fmt(r.sd)}`}`),
          h("td", { class: "num" }, fmt(r.median)),
          h("td", { class: "muted" }, r.base ? "—" : r.test),
          h("td", { class: "num", "data-p": r.p == null ? "" : String(r.p) }, r.p == null ? "—" : r.p.toFixed(3)),
        ),
      )),
    ),
    h("p", { class: "muted small" }, "Final best = each run's best real reward so far (* = a run still going). Exact two-sided p; with 5 seeds a signed-rank p is at least 0.0625, so no difference can reach 0.05 (the study report says the same)."),
  );
}
