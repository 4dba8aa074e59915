// Interactive SVG plots: line series (time series or top views with equal axes), wheel to
// zoom around the cursor, drag to pan, double-click to reset, hover for the nearest values.
import { h } from "./ui.js";

const NS = "http://www.w3.org/2000/svg";
const PAD = { l: 58, r: 14, t: 10, b: 34 };
const STRIP_H = 8; // px: the certification strip along the top of a time series
export const COLORS = ["#2f6fde", "#e4572e", "#17a398", "#8f5bd6", "#f0a202", "#4c566a"];

export function svg(tag, attrs = {}) {
  const el = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  return el;
}

function ticks(lo, hi, count) {
  const step0 = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0) || step0;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(v);
  return { values: out, digits: Math.max(0, -Math.floor(Math.log10(step))) };
}

function extent(series) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) {
    for (let i = 0; i < s.x.length; i++) {
      if (!Number.isFinite(s.y[i])) continue;
      x0 = Math.min(x0, s.x[i]); x1 = Math.max(x1, s.x[i]);
      y0 = Math.min(y0, s.y[i]); y1 = Math.max(y1, s.y[i]);
    }
  }
  if (!Number.isFinite(x0)) return { x0: 0, x1: 1, y0: 0, y1: 1 };
  const px = (x1 - x0) * 0.04 || 1, py = (y1 - y0) * 0.06 || 1;
  return { x0: x0 - px, x1: x1 + px, y0: y0 - py, y1: y1 + py };
}

// Make the view's metres-per-pixel equal on both axes (top views).
function equalize(view, w, ht) {
  const sx = (view.x1 - view.x0) / w, sy = (view.y1 - view.y0) / ht, s = Math.max(sx, sy);
  const cx = (view.x0 + view.x1) / 2, cy = (view.y0 + view.y1) / 2;
  return { x0: cx - (s * w) / 2, x1: cx + (s * w) / 2,
           y0: cy - (s * ht) / 2, y1: cy + (s * ht) / 2 };
}

// series: [{name, x, y, color?, dashed?, width?}] (a non-finite y breaks the line); bands:
// [{x0, x1, color, label}] drawn underneath; strip: [{x0, x1, color, label, status}] drawn as a
// thin bar along the top (the certification over time).
export function plot({ series, bands = [], strip = [], xLabel = "", yLabel = "", height = 260,
                       equal = false, width = 600, format = (v) => v.toFixed(3) }) {
  series = series.map((s, i) => ({ color: COLORS[i % COLORS.length], ...s }));
  const root = svg("svg", { viewBox: `0 0 ${width} ${height}`, role: "img" });
  const tip = h("div", { class: "tip", hidden: true });
  const legend = h("div", { class: "legend" }, series.map((s) =>
    h("span", {}, h("i", { style: `background:${s.color}` }), s.name)));
  const box = h("div", { class: "plot" }, root, tip, legend,
    h("div", { class: "hint" }, "scroll to zoom, drag to pan, double-click to reset"));
  let w = width - PAD.l - PAD.r;
  const ht = height - PAD.t - PAD.b;
  let home = equal ? equalize(extent(series), w, ht) : extent(series);
  let view = { ...home };
  // Draw at the container's pixel width (fonts stay 11-12 px), again when it changes.
  new ResizeObserver(() => {
    const px = Math.round(box.clientWidth);
    if (!px || px === width) return;
    const zoomed = view.x0 !== home.x0 || view.x1 !== home.x1;
    width = px;
    w = width - PAD.l - PAD.r;
    root.setAttribute("viewBox", `0 0 ${width} ${height}`);
    home = equal ? equalize(extent(series), w, ht) : extent(series);
    if (!zoomed) view = { ...home };
    else if (equal) view = equalize(view, w, ht);
    draw();
  }).observe(box);
  const X = (v) => PAD.l + ((v - view.x0) / (view.x1 - view.x0)) * w;
  const Y = (v) => PAD.t + ht - ((v - view.y0) / (view.y1 - view.y0)) * ht;

  function draw() {
    root.replaceChildren();
    const clip = svg("clipPath", { id: `c${Math.random().toString(36).slice(2)}` });
    clip.append(svg("rect", { x: PAD.l, y: PAD.t, width: w, height: ht }));
    root.append(clip);
    const body = svg("g", { "clip-path": `url(#${clip.id})` });
    for (const b of bands) {
      body.append(svg("rect", { x: X(b.x0), y: PAD.t, width: Math.max(X(b.x1) - X(b.x0), 0.5),
                                height: ht, fill: b.color, opacity: 0.35 }));
    }
    for (const b of strip) {
      const rect = svg("rect", { x: X(b.x0), y: PAD.t, width: Math.max(X(b.x1) - X(b.x0), 1),
        height: STRIP_H, fill: b.color, "data-status": b.status || "", class: "strip" });
      const title = svg("title");
      title.textContent = b.label;
      rect.append(title);
      body.append(rect);
    }
    const tx = ticks(view.x0, view.x1, 8), ty = ticks(view.y0, view.y1, 5);
    for (const v of tx.values) {
      root.append(svg("line", { x1: X(v), x2: X(v), y1: PAD.t, y2: PAD.t + ht,
                                stroke: "#eef0f4" }));
      const t = svg("text", { x: X(v), y: height - 18, "text-anchor": "middle", "font-size": 11,
                              fill: "#667085" });
      t.textContent = v.toFixed(tx.digits);
      root.append(t);
    }
    for (const v of ty.values) {
      root.append(svg("line", { x1: PAD.l, x2: PAD.l + w, y1: Y(v), y2: Y(v), stroke: "#eef0f4" }));
      const t = svg("text", { x: PAD.l - 6, y: Y(v) + 4, "text-anchor": "end", "font-size": 11,
                              fill: "#667085" });
      t.textContent = v.toFixed(ty.digits);
      root.append(t);
    }
    for (const s of series) {
      const step = Math.max(1, Math.floor(s.x.length / 3000));
      const runs = [[]];
      for (let i = 0; i < s.x.length; i += step) {
        if (Number.isFinite(s.y[i]) && Number.isFinite(s.x[i])) {
          runs[runs.length - 1].push(`${X(s.x[i]).toFixed(1)},${Y(s.y[i]).toFixed(1)}`);
        } else if (runs[runs.length - 1].length) runs.push([]);
      }
      for (const pts of runs.filter((r) => r.length)) {
        body.append(svg("polyline", { points: pts.join(" "), fill: "none", stroke: s.color,
          "stroke-width": s.width || 1.6, "stroke-dasharray": s.dashed ? "5 3" : "none",
          "stroke-linecap": "round", "data-series": s.name }));
      }
    }
    root.append(body);
    root.append(svg("rect", { x: PAD.l, y: PAD.t, width: w, height: ht, fill: "none",
                              stroke: "#d9dee7" }));
    const xl = svg("text", { x: PAD.l + w / 2, y: height - 3, "text-anchor": "middle",
                             "font-size": 12, fill: "#1d2430" });
    xl.textContent = xLabel;
    const yl = svg("text", { x: 12, y: PAD.t + ht / 2, "font-size": 12, fill: "#1d2430",
      "text-anchor": "middle", transform: `rotate(-90 12 ${PAD.t + ht / 2})` });
    yl.textContent = yLabel;
    root.append(xl, yl);
  }

  const toData = (event) => {
    const r = root.getBoundingClientRect(), k = width / r.width;
    const px = (event.clientX - r.left) * k, py = (event.clientY - r.top) * k;
    return { px, py, x: view.x0 + ((px - PAD.l) / w) * (view.x1 - view.x0),
             y: view.y0 + ((PAD.t + ht - py) / ht) * (view.y1 - view.y0) };
  };

  root.addEventListener("wheel", (event) => {
    event.preventDefault();
    const p = toData(event), f = event.deltaY > 0 ? 1.25 : 0.8;
    view = { x0: p.x - (p.x - view.x0) * f, x1: p.x + (view.x1 - p.x) * f,
             y0: equal ? p.y - (p.y - view.y0) * f : view.y0,
             y1: equal ? p.y + (view.y1 - p.y) * f : view.y1 };
    draw();
  }, { passive: false });
  let drag = null;
  root.addEventListener("mousedown", (event) => { drag = { p: toData(event), v: { ...view } }; });
  window.addEventListener("mouseup", () => { drag = null; });
  root.addEventListener("dblclick", () => { view = { ...home }; draw(); });
  root.addEventListener("mouseleave", () => { tip.hidden = true; });
  root.addEventListener("mousemove", (event) => {
    const p = toData(event);
    if (drag) {
      const dx = ((p.px - drag.p.px) / w) * (drag.v.x1 - drag.v.x0);
      const dy = ((p.py - drag.p.py) / ht) * (drag.v.y1 - drag.v.y0);
      view = { x0: drag.v.x0 - dx, x1: drag.v.x1 - dx, y0: drag.v.y0 + dy, y1: drag.v.y1 + dy };
      draw();
      return;
    }
    tip.replaceChildren(...nearest(p).map((line) => h("div", {}, line)));
    tip.hidden = false;
    const r = root.getBoundingClientRect();
    tip.style.left = `${Math.min(event.clientX - r.left + 12, r.width - 160)}px`;
    tip.style.top = `${event.clientY - r.top + 12}px`;
  });

  // Time series: the value of every series at the cursor's x; top views: the closest point.
  function nearest(p) {
    const lines = [];
    for (const s of series) {
      let best = -1, bestD = Infinity;
      for (let i = 0; i < s.x.length; i++) {
        if (!Number.isFinite(s.y[i])) continue;
        const d = equal ? (s.x[i] - p.x) ** 2 + (s.y[i] - p.y) ** 2 : Math.abs(s.x[i] - p.x);
        if (d < bestD) { bestD = d; best = i; }
      }
      if (best < 0) continue;
      lines.push(equal ? `${s.name}: x ${format(s.x[best])}, y ${format(s.y[best])}`
        + (s.t ? `, t ${s.t[best].toFixed(2)} s` : "")
        : `${s.name}: ${format(s.y[best])} @ ${s.x[best].toFixed(2)}`);
    }
    const band = bands.find((b) => p.x >= b.x0 && p.x <= b.x1);
    if (band && !equal) lines.push(band.label);
    const cert = strip.find((b) => p.x >= b.x0 && p.x <= b.x1);
    if (cert && !equal) lines.push(cert.label);
    return lines;
  }

  draw();
  return box;
}

// Horizontal bar chart (metric values side by side), e.g. APE/RPE statistics.
export function bars({ items, unit = "", width = 600 }) {
  const rowH = 22, height = items.length * rowH + 8;
  const max = Math.max(...items.map((i) => i.value)) || 1;
  const root = svg("svg", { viewBox: `0 0 ${width} ${height}`, role: "img" });
  items.forEach((item, k) => {
    const y = 4 + k * rowH, bw = ((width - 260) * item.value) / max;
    const label = svg("text", { x: 150, y: y + 15, "text-anchor": "end", "font-size": 12 });
    label.textContent = item.label;
    const value = svg("text", { x: 160 + bw + 6, y: y + 15, "font-size": 12, fill: "#667085" });
    value.textContent = `${item.value.toFixed(4)} ${unit}`;
    root.append(label, svg("rect", { x: 160, y: y + 3, width: Math.max(bw, 1), height: rowH - 8,
      fill: item.color || COLORS[0] }), value);
  });
  root.style.maxWidth = `${width}px`;
  return h("div", { class: "plot" }, root);
}
