// Voxel bodies (tiny SVG grids) and the canvas animation of a design walking in its world.

const SVG_NS = "http://www.w3.org/2000/svg";

/** EvoGym's palette: 0 empty, 1 rigid, 2 soft, 3 horizontal actuator, 4 vertical actuator, 5 fixed/terrain. */
export const VOXEL_COLORS = {
  0: "#ffffff",
  1: "#262626",
  2: "#afafaf",
  3: "#fd8e3f",
  4: "#6dafd6",
  5: "#5a463c",
};
export const VOXEL_NAMES = { 0: "empty", 1: "rigid", 2: "soft", 3: "h-actuator", 4: "v-actuator", 5: "fixed" };

/** An <svg> drawing of a body (rows x cols of voxel codes, row 0 on top). */
export function voxelGrid(body, size = 30, title) {
  const rows = Array.isArray(body) ? body.length : 0;
  const cols = rows ? Math.max(...body.map((r) => (Array.isArray(r) ? r.length : 0))) : 0;
  const svg = document.createElementNS(SVG_NS, "svg");
  const n = Math.max(rows, cols, 1);
  const cell = 10;
  svg.setAttribute("viewBox", `0 0 ${cols * cell || cell} ${rows * cell || cell}`);
  svg.setAttribute("width", String(Math.round((size * (cols || 1)) / n)));
  svg.setAttribute("height", String(Math.round((size * (rows || 1)) / n)));
  svg.setAttribute("class", "voxels");
  svg.setAttribute("data-testid", "voxel-grid");
  if (title) {
    const t = document.createElementNS(SVG_NS, "title");
    t.textContent = title;
    svg.appendChild(t);
  }
  for (let r = 0; r < rows; r++) {
    for (let c = 0; c < (body[r] || []).length; c++) {
      const v = body[r][c];
      const rect = document.createElementNS(SVG_NS, "rect");
      rect.setAttribute("x", String(c * cell));
      rect.setAttribute("y", String(r * cell));
      rect.setAttribute("width", String(cell));
      rect.setAttribute("height", String(cell));
      rect.setAttribute("fill", VOXEL_COLORS[v] || "#f0f");
      rect.setAttribute("class", v ? "voxel" : "voxel empty");
      rect.setAttribute("data-material", String(v));
      svg.appendChild(rect);
    }
  }
  return svg;
}

/**
 * Plays `/designs/{eval_id}/frames` payloads on a <canvas>: camera follows robot_com, y up, loops.
 * The static world (`world`: all-fixed objects such as the ground, sent once) is drawn under every
 * frame's moving polygons (the robot, packages, beams, ...).
 */
export class RobotPlayer {
  constructor(canvas, { stepEl, playBtn, scrub, onChange } = {}) {
    this.canvas = canvas;
    this.stepEl = stepEl;
    this.playBtn = playBtn;
    this.scrub = scrub;
    this.onChange = onChange;
    this.data = null;
    this.i = 0;
    this.playing = false;
    this.fps = 30;
    this.span = 3.2; // simulator units across the canvas width (voxel edge = 0.1)
    this.raf = null;
    this.last = 0;
    this.hold = 0;
    this._tick = (t) => this.tick(t);
    if (playBtn) playBtn.addEventListener("click", () => this.toggle());
    if (scrub)
      scrub.addEventListener("input", () => {
        this.pause();
        this.seek(Number(scrub.value));
      });
    this.canvas.dataset.state = "empty";
    this.draw();
  }

  load(data) {
    this.data = data && Array.isArray(data.frames) && data.frames.length ? data : null;
    // where the world starts: the camera stops there instead of showing empty space left of it
    let lo = Infinity;
    for (const p of (this.data && this.data.world) || []) for (const q of p.corners || []) lo = Math.min(lo, q[0]);
    this.worldMinX = Number.isFinite(lo) ? lo : null;
    this.i = 0;
    if (this.scrub) {
      this.scrub.max = String(this.data ? this.data.frames.length - 1 : 0);
      this.scrub.value = "0";
      this.scrub.disabled = !this.data;
    }
    this.canvas.dataset.evalId = data ? String(data.eval_id) : "";
    this.draw();
    if (this.data) this.play();
    else this.pause();
  }

  clear(message) {
    this.data = null;
    this.message = message || "";
    this.pause();
    this.canvas.dataset.state = "empty";
    this.draw();
  }

  play() {
    if (!this.data) return;
    this.playing = true;
    this.last = 0;
    this.canvas.dataset.state = "playing";
    if (this.playBtn) {
      this.playBtn.textContent = "Pause";
      this.playBtn.setAttribute("aria-pressed", "true");
    }
    if (!this.raf) this.raf = requestAnimationFrame(this._tick);
  }

  pause() {
    this.playing = false;
    if (this.data) this.canvas.dataset.state = "paused";
    if (this.playBtn) {
      this.playBtn.textContent = "Play";
      this.playBtn.setAttribute("aria-pressed", "false");
    }
    if (this.raf) cancelAnimationFrame(this.raf);
    this.raf = null;
  }

  toggle() {
    if (this.playing) this.pause();
    else this.play();
  }

  seek(i) {
    if (!this.data) return;
    this.i = Math.max(0, Math.min(this.data.frames.length - 1, i | 0));
    this.draw();
  }

  tick(t) {
    this.raf = null;
    if (!this.playing || !this.data) return;
    if (!this.last) this.last = t;
    const dt = 1000 / this.fps;
    if (t - this.last >= dt) {
      const n = Math.min(5, Math.floor((t - this.last) / dt));
      this.last += n * dt;
      const end = this.data.frames.length - 1;
      if (this.i >= end) {
        // hold the last frame briefly, then loop
        this.hold += n;
        if (this.hold > this.fps * 0.6) {
          this.hold = 0;
          this.i = 0;
        }
      } else {
        this.i = Math.min(end, this.i + n);
      }
      this.draw();
    }
    this.raf = requestAnimationFrame(this._tick);
  }

  destroy() {
    this.pause();
    this.data = null;
  }

  draw() {
    const cv = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const cw = cv.clientWidth || 640;
    const ch = cv.clientHeight || 280;
    if (cv.width !== Math.round(cw * dpr) || cv.height !== Math.round(ch * dpr)) {
      cv.width = Math.round(cw * dpr);
      cv.height = Math.round(ch * dpr);
    }
    const ctx = cv.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fafaf5";
    ctx.fillRect(0, 0, cw, ch);
    if (!this.data) {
      ctx.fillStyle = "#777";
      ctx.font = "14px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillText(this.message || "no design loaded", cw / 2, ch / 2);
      if (this.stepEl) this.stepEl.textContent = "–";
      return;
    }
    const frames = this.data.frames;
    const f = frames[this.i];
    const com = f.robot_com || [0, 0];
    const scale = cw / this.span;
    const half = cw / 2 / scale;
    const cx = this.worldMinX == null ? com[0] : Math.max(com[0], this.worldMinX + half - 0.05);
    const cy = com[1] + 0.25;
    const X = (x) => (x - cx) * scale + cw / 2;
    const Y = (y) => ch / 2 - (y - cy) * scale;
    const xmin = cx - cw / 2 / scale - 0.2;
    const xmax = cx + cw / 2 / scale + 0.2;

    // world grid every 0.5 units so motion reads even on flat terrain
    ctx.strokeStyle = "#e6e6dc";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let gx = Math.floor(xmin * 2) / 2; gx <= xmax; gx += 0.5) {
      ctx.moveTo(X(gx), 0);
      ctx.lineTo(X(gx), ch);
    }
    ctx.stroke();

    const world = this.data.world || [];
    const polys = f.polygons || [];
    const drawPoly = (p, robot) => {
      const c = p.corners;
      if (!c || c.length < 3) return;
      let lo = Infinity;
      let hi = -Infinity;
      for (const q of c) {
        lo = Math.min(lo, q[0]);
        hi = Math.max(hi, q[0]);
      }
      if (hi < xmin || lo > xmax) return;
      ctx.beginPath();
      ctx.moveTo(X(c[0][0]), Y(c[0][1]));
      for (let k = 1; k < c.length; k++) ctx.lineTo(X(c[k][0]), Y(c[k][1]));
      ctx.closePath();
      ctx.fillStyle = VOXEL_COLORS[p.material] || "#c0c";
      ctx.fill();
      ctx.strokeStyle = robot ? "#1e1e1e" : "rgba(255,255,255,0.25)";
      ctx.lineWidth = robot ? 1 : 0.6;
      ctx.stroke();
    };
    for (const p of world) if (p.material !== 0) drawPoly(p, false);
    for (const p of polys) if (p.object !== "robot" && p.material !== 0) drawPoly(p, false);
    for (const p of polys) if (p.object === "robot" && p.material !== 0) drawPoly(p, true);

    ctx.fillStyle = "#333";
    ctx.font = "12px ui-monospace, monospace";
    ctx.textAlign = "left";
    const steps = this.data.steps ?? frames[frames.length - 1].step;
    ctx.fillText(`${this.data.task || ""}  eval ${this.data.eval_id}  step ${f.step} / ${steps}  x = ${com[0].toFixed(2)}`, 8, 16);

    if (this.stepEl) this.stepEl.textContent = String(f.step);
    if (this.scrub && Number(this.scrub.value) !== this.i) this.scrub.value = String(this.i);
    cv.dataset.frame = String(this.i);
    if (this.onChange) this.onChange(f, this.i);
  }
}
