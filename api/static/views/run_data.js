// Run page data: what every section reads, fetched together by run.js.

import { TERMINAL, allEvaluations, api, describeError } from "../api.js";

/** The run page's state: the run detail (with the server's best_so_far curve), generations, rows. */
export function runState() {
  return { run: null, gens: [], realRows: [], auditRows: [], surrogateRows: [], surrogateFor: -1 };
}

/** The real (or audit) row of each candidate id. */
export function realByCandidate(state) {
  const m = new Map();
  for (const r of [...state.auditRows, ...state.realRows]) if (r.candidate_id != null) m.set(r.candidate_id, r);
  return m;
}

/** Fetch the run detail, generations and rows into ``state``; the surrogate rows only when the
 * generation count moved (or the run ended). Returns the errors, one line per failed fetch. */
export async function loadRun(state, runId, disposed) {
  const enc = encodeURIComponent(runId);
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
  if (disposed()) return errors;
  if (detail) state.run = detail;
  if (Array.isArray(g)) state.gens = g.slice().sort((a, b) => a.generation - b.generation);
  if (real) state.realRows = real;
  if (audit) state.auditRows = audit;
  const terminal = state.run && TERMINAL.has(state.run.status);
  if (state.gens.length !== state.surrogateFor || terminal) {
    const s = await grab(allEvaluations(runId, "surrogate"), "surrogate evaluations");
    if (disposed()) return errors;
    if (s) {
      state.surrogateRows = s;
      state.surrogateFor = state.gens.length;
    }
  }
  return errors;
}
