// Run page: composes its sections (run_header, run_curves, run_surrogate, run_tau, run_design,
// run_evaluations) over one state (run_data), refreshed together; live over SSE.

import { TERMINAL, debounced, liveStream } from "../api.js";
import { h } from "../dom.js";
import { curvesPanel } from "./run_curves.js";
import { loadRun, runState } from "./run_data.js";
import { designViewer } from "./run_design.js";
import { evaluationsTable } from "./run_evaluations.js";
import { runHeader } from "./run_header.js";
import { surrogatePanel } from "./run_surrogate.js";
import { tauPanel } from "./run_tau.js";
import { liveBadge, setLive } from "./runs.js";

export function runView(root, runId) {
  const enc = encodeURIComponent(runId);
  let disposed = false;
  const isDisposed = () => disposed;
  const state = runState();
  let stream = null;
  let finished = false;

  const live = liveBadge("run-live");
  const header = runHeader(root, runId, live, {
    schedule: (ms) => schedule(ms),
    resumed: () => {
      finished = false;
      openStream();
    },
  });
  const curves = curvesPanel();
  const scatter = surrogatePanel(() => scatter.render(state));
  const tau = tauPanel();
  root.append(h("section", { class: "charts" }, ...curves.figs, scatter.fig, tau.fig));
  const viewer = designViewer(root, runId, isDisposed, { showingBest: (evalId) => table.showPlaying(evalId) });
  const table = evaluationsTable(root, runId, state, viewer, isDisposed);

  async function refreshAll() {
    const errors = await loadRun(state, runId, isDisposed);
    if (disposed) return;
    header.showFetchErrors(errors, state.run);
    header.render(state);
    curves.render(state);
    scatter.render(state);
    tau.render(state);
    table.renderFailed();
    table.updateGenOptions();
    await Promise.all([viewer.loadBest(state.run), table.refresh()]);
    if (state.run && TERMINAL.has(state.run.status)) finish();
    else if (state.run) openStream();
  }
  const schedule = debounced(refreshAll, 400, 2000);

  function finish() {
    finished = true;
    if (stream) {
      stream.close();
      stream = null;
    }
    setLive(live, "closed");
    live.textContent = `run ${state.run ? state.run.status : "finished"}`;
  }

  function openStream() {
    if (stream || disposed || finished) return;
    stream = liveStream(
      `/api/runs/${enc}/events`,
      {
        status: (d) => {
          header.applyStatus(d, state.run);
          if (d && TERMINAL.has(d.status)) {
            window.dispatchEvent(new CustomEvent("aiea-runs-changed")); // the header's active-runs count
            // the server ends the stream once everything was sent; fetch the final state once
            if (stream) {
              stream.close();
              stream = null;
            }
            schedule(0);
          } else if (state.run && d && d.status !== state.run.status) schedule();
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
    viewer.destroy();
  };
}
