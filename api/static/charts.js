// Small inline-SVG charts: axes, ticks, grid, lines, step lines, bands, scatter, bars, legend.

const SVG_NS = "http://www.w3.org/2000/svg";

// An algorithm's colour is the registry's (GET /api/algorithms, `colour`; the study report's
// figures use the same): the view passes the list it fetched. EXTRA: for a run of an algorithm
// the registry no longer lists, or when the list could not be fetched.
const EXTRA = ["#db2777", "#4b5563", "#65a30d", "#0d9488", "#9333ea", "#b45309"];

export function algoColor(name, i = 0, registry = []) {
  const entry = registry.find((a) => a.name === name);
  return (entry && entry.colour) || EXTRA[i % EXTRA.length];
}

// viridis-like stops for a sequential scale (generation colouring)
const STOPS = [
  [68, 1, 84],
  [59, 82, 139],
  [33, 145, 140],
  [94, 201, 98],
  [253, 231, 37],
];

/** t in [0, 1] -> css colour on a sequential scale. */
export function seqColor(t) {
  t = Math.max(0, Math.min(1, Number.isFinite(t) ? t : 0)) * 0.92; // skip the palest yellow
  const pos = t * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(pos));
  const f = pos - i;
  const c = STOPS[i].map((v, k) => Math.round(v + (STOPS[i + 1][k] - v) * f));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

function el(name, attrs = {}, text) {
  const e = document.createElementNS(SVG_NS, name);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
}

/** Nice tick values covering [lo, hi], about `count` of them. */
export function niceTicks(lo, hi, count = 5, integer = false) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return [];
  if (hi < lo) [lo, hi] = [hi, lo];
  const span = hi - lo || Math.abs(hi) || 1;
  let step = Math.pow(10, Math.floor(Math.log10(span / count)));
  const err = (span / count) / step;
  if (err >= 7.5) step *= 10;
  else if (err >= 3.5) step *= 5;
  else if (err >= 1.5) step *= 2;
  if (integer) step = Math.max(1, Math.round(step));
  const start = Math.ceil(lo / step - 1e-9) * step;
  const ticks = [];
  for (let v = start; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return ticks;
}

function tickFormat(ticks) {
  if (ticks.length < 2) return (v) => fmtNum(v);
  const step = Math.abs(ticks[1] - ticks[0]);
  const dec = step >= 1 ? 0 : Math.min(6, Math.ceil(-Math.log10(step) - 1e-9));
  return (v) => v.toFixed(dec);
}

function fmtNum(v) {
  if (!Number.isFinite(v)) return "";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(1);
  return String(Math.round(v * 1000) / 1000);
}

const finite = (v) => typeof v === "number" && Number.isFinite(v);

/** A centred message wrapped into lines that fit the chart's width (one <text>, a <tspan> per line). */
export function emptyText(message, W, H) {
  const perLine = Math.max(12, Math.floor((W - 24) / 7)); // ~7 px per character at the chart's 13 px font
  const lines = [];
  for (const word of String(message).split(/\s+/)) {
    const last = lines[lines.length - 1];
    if (last !== undefined && (last + " " + word).length <= perLine) lines[lines.length - 1] = last + " " + word;
    else lines.push(word);
  }
  const lineH = 17;
  const y0 = H / 2 - ((lines.length - 1) * lineH) / 2;
  const text = el("text", { x: W / 2, y: y0, "text-anchor": "middle", class: "chart-empty" });
  lines.forEach((line, i) => text.appendChild(el("tspan", { x: W / 2, y: y0 + i * lineH }, line)));
  return text;
}

/**
 * Draw a chart into `container` (its content is replaced).
 * opts: { width, height, xLabel, yLabel, series, xDomain, yDomain, diagonal, xInteger, empty, ariaLabel }
 * series: { name, color, type: "line"|"step"|"scatter"|"bar"|"band", points: [{x, y, title}],
 *           band: [{x, lo, hi}], dash, width, radius, opacity, legend (default true), testid }
 */
export function drawChart(container, opts) {
  const W = opts.width || 560;
  const H = opts.height || 280;
  const series = (opts.series || []).filter(Boolean);
  const svg = el("svg", {
    viewBox: `0 0 ${W} ${H}`,
    class: "chart",
    role: "img",
    "aria-label": opts.ariaLabel || opts.yLabel || "chart",
    preserveAspectRatio: "xMidYMid meet",
  });

  // data extent
  const xs = [];
  const ys = [];
  for (const s of series) {
    for (const p of s.points || []) {
      if (finite(p.x)) xs.push(p.x);
      if (finite(p.y)) ys.push(p.y);
    }
    for (const b of s.band || []) {
      if (finite(b.x)) xs.push(b.x);
      if (finite(b.lo)) ys.push(b.lo);
      if (finite(b.hi)) ys.push(b.hi);
    }
  }
  const hasBar = series.some((s) => s.type === "bar");
  if (hasBar) ys.push(0);

  // legend layout (top strip)
  const legendItems = series.filter((s) => s.legend !== false && s.name);
  const legendRows = [];
  {
    let row = [];
    let x = 0;
    const maxW = W - 70;
    for (const s of legendItems) {
      const w = 22 + s.name.length * 6.3 + 14;
      if (x + w > maxW && row.length) {
        legendRows.push(row);
        row = [];
        x = 0;
      }
      row.push({ s, x, w });
      x += w;
    }
    if (row.length) legendRows.push(row);
  }
  const m = { left: 56, right: 14, top: 10 + legendRows.length * 16, bottom: 40 };
  const pw = W - m.left - m.right;
  const ph = H - m.top - m.bottom;

  if (!xs.length || !ys.length) {
    svg.appendChild(emptyText(opts.empty || "no data yet", W, H));
    container.replaceChildren(svg);
    return svg;
  }

  let [x0, x1] = opts.xDomain || [Math.min(...xs), Math.max(...xs)];
  let [y0, y1] = opts.yDomain || [Math.min(...ys), Math.max(...ys)];
  if (opts.diagonal) {
    const lo = Math.min(x0, y0);
    const hi = Math.max(x1, y1);
    x0 = y0 = lo;
    x1 = y1 = hi;
  }
  if (x0 === x1) {
    x0 -= opts.xInteger ? 1 : 0.5;
    x1 += opts.xInteger ? 1 : 0.5;
  }
  if (y0 === y1) {
    y0 -= 0.5;
    y1 += 0.5;
  }
  if (hasBar) {
    x0 -= 0.5;
    x1 += 0.5;
  }
  if (!opts.yDomain) {
    const pad = (y1 - y0) * 0.06;
    y0 -= hasBar && y0 === 0 ? 0 : pad;
    y1 += pad;
  }
  if (!opts.xDomain && opts.diagonal) {
    const pad = (x1 - x0) * 0.06;
    x0 -= pad;
    x1 += pad;
    y0 = x0;
    y1 = x1;
  }
  const sx = (v) => m.left + ((v - x0) / (x1 - x0)) * pw;
  const sy = (v) => m.top + ph - ((v - y0) / (y1 - y0)) * ph;

  // grid + ticks
  const g = el("g", { class: "axes" });
  const xt = niceTicks(x0, x1, Math.max(2, Math.round(pw / 80)), opts.xInteger).filter((v) => v >= x0 && v <= x1);
  const yt = niceTicks(y0, y1, Math.max(2, Math.round(ph / 45))).filter((v) => v >= y0 && v <= y1);
  const fx = tickFormat(xt);
  const fy = tickFormat(yt);
  for (const v of yt) {
    g.appendChild(el("line", { x1: m.left, x2: m.left + pw, y1: sy(v), y2: sy(v), class: "grid" }));
    g.appendChild(el("text", { x: m.left - 6, y: sy(v) + 4, "text-anchor": "end", class: "tick" }, fy(v)));
  }
  for (const v of xt) {
    g.appendChild(el("line", { x1: sx(v), x2: sx(v), y1: m.top, y2: m.top + ph, class: "grid" }));
    g.appendChild(el("text", { x: sx(v), y: m.top + ph + 15, "text-anchor": "middle", class: "tick" }, fx(v)));
  }
  g.appendChild(el("line", { x1: m.left, x2: m.left + pw, y1: m.top + ph, y2: m.top + ph, class: "axis" }));
  g.appendChild(el("line", { x1: m.left, x2: m.left, y1: m.top, y2: m.top + ph, class: "axis" }));
  if (opts.xLabel)
    g.appendChild(el("text", { x: m.left + pw / 2, y: H - 6, "text-anchor": "middle", class: "axis-label" }, opts.xLabel));
  if (opts.yLabel)
    g.appendChild(
      el(
        "text",
        { x: 0, y: 0, transform: `translate(13 ${m.top + ph / 2}) rotate(-90)`, "text-anchor": "middle", class: "axis-label" },
        opts.yLabel,
      ),
    );
  svg.appendChild(g);

  // clip to the plot area
  const clipId = "clip" + Math.random().toString(36).slice(2, 9);
  const defs = el("defs");
  const cp = el("clipPath", { id: clipId });
  cp.appendChild(el("rect", { x: m.left, y: m.top - 4, width: pw, height: ph + 8 }));
  defs.appendChild(cp);
  svg.appendChild(defs);
  const plot = el("g", { "clip-path": `url(#${clipId})` });
  svg.appendChild(plot);

  if (opts.diagonal) {
    plot.appendChild(el("line", { x1: sx(x0), y1: sy(x0), x2: sx(x1), y2: sy(x1), class: "diagonal" }));
  }
  if (hasBar && y0 < 0) {
    plot.appendChild(el("line", { x1: m.left, x2: m.left + pw, y1: sy(0), y2: sy(0), class: "axis" }));
  }

  // bar width from the spacing of bar x values
  const barXs = [...new Set(series.filter((s) => s.type === "bar").flatMap((s) => s.points.map((p) => p.x)))].sort(
    (a, b) => a - b,
  );
  let minGap = 1;
  for (let i = 1; i < barXs.length; i++) minGap = Math.min(minGap, barXs[i] - barXs[i - 1]);
  const barW = Math.max(2, Math.min(40, (minGap / (x1 - x0)) * pw * 0.7));

  for (const s of series) {
    const color = s.color || "#333";
    const sg = el("g", { class: `series series-${s.type || "line"}`, "data-series": s.name || "", "data-testid": s.testid });
    if (s.band && s.band.length) {
      const pts = s.band.filter((b) => finite(b.x) && finite(b.lo) && finite(b.hi));
      if (pts.length) {
        let d = "M" + pts.map((b) => `${sx(b.x).toFixed(1)},${sy(b.hi).toFixed(1)}`).join("L");
        d += "L" + pts.slice().reverse().map((b) => `${sx(b.x).toFixed(1)},${sy(b.lo).toFixed(1)}`).join("L") + "Z";
        sg.appendChild(el("path", { d, fill: color, "fill-opacity": s.bandOpacity ?? 0.18, stroke: "none", class: "band" }));
      }
    }
    const pts = (s.points || []).filter((p) => finite(p.x));
    if (s.type === "scatter") {
      for (const p of pts) {
        if (!finite(p.y)) continue;
        const c = el("circle", {
          cx: sx(p.x).toFixed(1),
          cy: sy(p.y).toFixed(1),
          r: s.radius || 3.5,
          fill: s.hollow ? "none" : p.color || color,
          "fill-opacity": s.opacity ?? 0.85,
          stroke: s.hollow ? p.color || color : s.stroke || "#fff",
          "stroke-width": s.hollow ? 1.5 : 0.8,
          class: "point",
        });
        if (p.title) c.appendChild(el("title", {}, p.title));
        sg.appendChild(c);
      }
    } else if (s.type === "bar") {
      for (const p of pts) {
        if (!finite(p.y)) continue;
        const ya = sy(Math.max(0, p.y));
        const yb = sy(Math.min(0, p.y));
        const r = el("rect", {
          x: (sx(p.x) - barW / 2).toFixed(1),
          y: ya.toFixed(1),
          width: barW.toFixed(1),
          height: Math.max(1, yb - ya).toFixed(1),
          fill: p.color || color,
          class: "bar",
        });
        if (p.title) r.appendChild(el("title", {}, p.title));
        sg.appendChild(r);
      }
    } else if (s.type !== "band") {
      // line / step: break at missing y
      let d = "";
      let prev = null;
      for (const p of pts) {
        if (!finite(p.y)) {
          prev = null;
          continue;
        }
        const X = sx(p.x).toFixed(1);
        const Y = sy(p.y).toFixed(1);
        if (!prev) d += `M${X},${Y}`;
        else if (s.type === "step") d += `H${X}V${Y}`;
        else d += `L${X},${Y}`;
        prev = p;
      }
      if (d) {
        sg.appendChild(
          el("path", {
            d,
            fill: "none",
            stroke: color,
            "stroke-width": s.width || 2,
            "stroke-dasharray": s.dash,
            "stroke-linejoin": "round",
            class: "line",
          }),
        );
      }
      if (s.markers) {
        for (const p of pts) {
          if (!finite(p.y)) continue;
          const c = el("circle", { cx: sx(p.x).toFixed(1), cy: sy(p.y).toFixed(1), r: 2.6, fill: color, class: "marker" });
          if (p.title) c.appendChild(el("title", {}, p.title));
          sg.appendChild(c);
        }
      }
    }
    plot.appendChild(sg);
  }

  // legend
  const lg = el("g", { class: "legend" });
  legendRows.forEach((row, r) => {
    for (const { s, x } of row) {
      const ly = 12 + r * 16;
      const lx = m.left + x;
      const color = s.color || "#333";
      if (s.type === "scatter")
        lg.appendChild(
          el("circle", { cx: lx + 8, cy: ly - 4, r: 4, fill: s.hollow ? "none" : color, stroke: color, "stroke-width": s.hollow ? 1.5 : 0 }),
        );
      else if (s.type === "bar" || s.type === "band")
        lg.appendChild(el("rect", { x: lx, y: ly - 9, width: 16, height: 10, fill: color, "fill-opacity": s.type === "band" ? 0.3 : 1 }));
      else {
        if (s.band && s.band.length)
          lg.appendChild(el("rect", { x: lx, y: ly - 9, width: 16, height: 10, fill: color, "fill-opacity": 0.2 }));
        lg.appendChild(
          el("line", { x1: lx, x2: lx + 16, y1: ly - 4, y2: ly - 4, stroke: color, "stroke-width": 2.5, "stroke-dasharray": s.dash }),
        );
      }
      lg.appendChild(el("text", { x: lx + 21, y: ly, class: "legend-text" }, s.name));
    }
  });
  svg.appendChild(lg);

  container.replaceChildren(svg);
  return svg;
}
