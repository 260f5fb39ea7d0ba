// Run page design viewer: the best robot's grid and an animation of a design walking in its
// world (the best one, or an evaluation picked in the table).

import { api, describeError } from "../api.js";
import { fmt, h } from "../dom.js";
import { RobotPlayer, VOXEL_COLORS, VOXEL_NAMES, voxelGrid } from "../robot.js";

/** Build the viewer into ``root``; ``hooks.showingBest(evalId)`` is told when "Show best" is clicked. */
export function designViewer(root, runId, disposed, hooks) {
  const enc = encodeURIComponent(runId);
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

  const viewer = { bestRecord: null, design: { evalId: null, auto: true }, canvas };
  let frameReq = 0;

  viewer.loadBest = async (run) => {
    if (!run || run.best_eval_id == null) return;
    if (viewer.bestRecord && viewer.bestRecord.eval_id === run.best_eval_id) return;
    try {
      const b = await api(`/api/runs/${enc}/best`);
      if (disposed()) return;
      viewer.bestRecord = b;
      bestBody.replaceChildren(voxelGrid(b.body, 120, `best: eval ${b.eval_id}`));
      bestBody.dataset.evalId = String(b.eval_id);
      bestInfo.replaceChildren(
        h("div", {}, `eval ${b.eval_id} · generation ${b.generation}`),
        h("div", {}, "real reward ", h("b", {}, fmt(b.real_reward))),
        h("div", { class: "muted" }, `${fmt(b.actuators)} actuators · a* ${fmt(b.steps)} steps`),
      );
      if (viewer.design.auto) viewer.loadDesign(b.eval_id, "best", true);
    } catch (err) {
      if (err.status === 404) return; // none yet
      bestInfo.textContent = describeError(err);
    }
  };

  viewer.loadDesign = async (evalId, label, auto = false) => {
    viewer.design = { evalId, auto };
    showBest.hidden = auto;
    const req = ++frameReq;
    robotLabel.textContent = `— eval ${evalId}${label ? " (" + label + ")" : ""}`;
    robotMsg.textContent = "simulating the design's a* …";
    robotMsg.className = "muted small";
    try {
      const data = await api(`/api/runs/${enc}/designs/${encodeURIComponent(evalId)}/frames?every=4`);
      if (disposed() || req !== frameReq) return;
      player.load(data);
      robotMsg.textContent = `${data.frames.length} frames, every ${data.every} steps of ${data.steps}; the camera follows the robot's centre of mass.`;
    } catch (err) {
      if (disposed() || req !== frameReq) return;
      player.clear("no animation");
      robotMsg.textContent = describeError(err);
      robotMsg.className = "error-text small";
    }
  };

  showBest.addEventListener("click", () => {
    if (!viewer.bestRecord) return;
    viewer.loadDesign(viewer.bestRecord.eval_id, "best", true);
    hooks.showingBest(viewer.bestRecord.eval_id);
  });

  viewer.destroy = () => player.destroy();
  return viewer;
}
