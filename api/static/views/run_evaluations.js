// Run page evaluations table: server-side pages (kind and generation filters, sorting), failed
// evaluations listed above it; a row with a trained design animates it in the design viewer.

import { api, describeError, qs } from "../api.js";
import { fmt, h } from "../dom.js";
import { voxelGrid } from "../robot.js";
import { realByCandidate } from "./run_data.js";

// The keys the API sorts by: the enum of its ``sort`` parameter in the OpenAPI document (the server's
// queries.SORT_KEYS), so the table keeps no list of its own.
let sortKeys = null;
function sortableKeys() {
  sortKeys ??= api("/openapi.json").then((doc) => {
    for (const item of Object.values(doc.paths || {}))
      for (const op of Object.values(item))
        for (const p of op.parameters || []) if (p.name === "sort" && p.schema && p.schema.enum) return new Set(p.schema.enum);
    return new Set();
  });
  return sortKeys;
}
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

/** Build the table into ``root``; ``state`` is the page's data, ``viewer`` the design viewer. */
export function evaluationsTable(root, runId, state, viewer, disposed) {
  const enc = encodeURIComponent(runId);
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
  let SORTABLE = new Set(); // filled from the API's schema below

  function renderFailed() {
    const failed = [...state.realRows, ...state.auditRows].filter((r) => r.status === "failed");
    failedBox.hidden = !failed.length;
    failedBox.replaceChildren(
      h("b", {}, `${failed.length} failed evaluation${failed.length === 1 ? "" : "s"}:`),
      h("ul", {}, failed.slice(0, 20).map((r) => h("li", {}, `eval ${r.eval_id} (gen ${r.generation}, ${r.kind}): `, h("code", {}, r.error || "no message")))),
    );
  }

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
              refresh();
            });
          return th;
        }),
      ),
    );
  }

  function cell(r, k) {
    const v = r[k];
    if (k === "body") return h("td", { class: "body-cell" }, Array.isArray(v) ? voxelGrid(v, 44) : "—");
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

  /** The eval id whose design a row animates (a surrogate row: its candidate's real one), or null. */
  function playable(r) {
    if (r.kind !== "surrogate") return r.eval_id != null && r.status === "ok" ? r.eval_id : null;
    const rr = realByCandidate(state).get(r.candidate_id);
    return rr && rr.eval_id != null && rr.status === "ok" ? rr.eval_id : null;
  }

  async function refresh() {
    try {
      const res = await api(
        `/api/runs/${enc}/evaluations` +
          qs({ kind: tstate.kind, generation: tstate.generation, offset: tstate.offset, limit: tstate.limit, sort: tstate.sort, order: tstate.order }),
      );
      if (disposed()) return;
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
                  class: [target != null ? "clickable" : "", r.status === "failed" ? "row-failed" : "", viewer.design.evalId != null && target === viewer.design.evalId ? "playing" : ""].join(" ").trim(),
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
                  const best = viewer.bestRecord;
                  viewer.loadDesign(target, best && best.eval_id === target ? "best" : "clicked row", false);
                  for (const o of tbody.querySelectorAll("tr.playing")) o.classList.remove("playing");
                  tr.classList.add("playing");
                  viewer.canvas.scrollIntoView({ block: "nearest", behavior: "smooth" });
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
      if (disposed()) return;
      tableError.hidden = false;
      tableError.textContent = describeError(err);
    }
  }

  /** Mark the rows of ``evalId``'s design as playing (not its surrogate rows). */
  function showPlaying(evalId) {
    for (const tr of tbody.querySelectorAll("tr[data-eval-id]")) tr.classList.toggle("playing", tr.dataset.evalId === String(evalId) && tr.dataset.kind !== "surrogate");
  }

  /** Generation filter options up to the newest generation seen. */
  function updateGenOptions() {
    const maxGen = Math.max(-1, ...state.gens.map((g) => g.generation), ...state.realRows.map((r) => r.generation ?? -1));
    const have = genSel.options.length - 1;
    for (let g = have; g <= maxGen; g++) genSel.appendChild(h("option", { value: g }, `generation ${g}`));
  }

  renderHead();
  sortableKeys()
    .then((keys) => {
      if (disposed()) return;
      SORTABLE = keys;
      renderHead();
    })
    .catch(() => {}); // without the schema the table still pages and filters, unsorted headers
  kindSel.addEventListener("change", () => {
    tstate.kind = kindSel.value;
    tstate.offset = 0;
    refresh();
  });
  genSel.addEventListener("change", () => {
    tstate.generation = genSel.value;
    tstate.offset = 0;
    refresh();
  });
  sizeSel.addEventListener("change", () => {
    tstate.limit = Number(sizeSel.value);
    tstate.offset = 0;
    refresh();
  });
  prev.addEventListener("click", () => {
    tstate.offset = Math.max(0, tstate.offset - tstate.limit);
    refresh();
  });
  next.addEventListener("click", () => {
    tstate.offset += tstate.limit;
    refresh();
  });

  return { refresh, renderFailed, showPlaying, updateGenOptions };
}
