// Result views shared by the run and compare pages: trajectory top views, the certification
// timeline, the diagnostics time series with the map factor's degeneracy timeline, and
// evaluation metric tables.
import { api } from "./api.js";
import { parseCsv, parseTrajectory, transformed } from "./parse.js";
import { bars, plot, svg } from "./plot.js";
import { fmt, h, numCell, table } from "./ui.js";

export const MODE_COLORS = { full: "#c9ecd3", partial: "#f6c667", skipped: "#f08c8c",
                             scan_skipped: "#c7ccd6", disabled: "#c7ccd6" };

export const STATUS_COLORS = { certified: "#3fb56b", bridged: "#f0a202", lost: "#d64545" };
const TIMELINE_WIDTH = 1000; // viewBox units; the strip stretches to the card
const MIN_BAND = 1.5; // a single uncertified frame of a long run stays visible

// Consecutive frames with the same certification status become one band. From diagnostics.csv
// rows (seconds from the first frame; a frame lasts until the next one), else from the
// verdict's segments (frame numbers).
export function certificationBands(rows, quality) {
  const reasons = Object.fromEntries((quality?.segments || []).map((s) => [s.frames[0],
                                                                           s.reason]));
  const framed = rows.filter((r) => r.status && r.frame >= 0);
  const bands = [];
  if (framed.length) {
    const t0 = framed[0].t, n = framed.length;
    const period = n > 1 ? (framed[n - 1].t - t0) / (n - 1) : 0.1;
    for (const r of framed) {
      const x = r.t - t0, last = bands[bands.length - 1];
      if (last && last.status === r.status) { last.x1 = x + period; last.f1 = r.frame; continue; }
      bands.push({ status: r.status, x0: x, x1: x + period, f0: r.frame, f1: r.frame,
                   reason: reasons[r.frame] ?? r.status_reason ?? "" });
    }
    return { bands, unit: "s" };
  }
  const total = Object.values(quality?.frames || {}).reduce((a, b) => a + b, 0);
  let next = 0;
  for (const seg of quality?.segments || []) {
    const [f0, f1] = seg.frames;
    if (f0 > next) bands.push({ status: "certified", x0: next, x1: f0, f0: next, f1: f0 - 1 });
    bands.push({ status: seg.status, x0: f0, x1: f1 + 1, f0, f1, reason: seg.reason });
    next = f1 + 1;
  }
  if (total > next) bands.push({ status: "certified", x0: next, x1: total, f0: next,
                                 f1: total - 1 });
  return { bands, unit: "frame" };
}

// The strip of certified / bridged / lost bands over the run, with a legend of frame counts.
export function certificationTimeline(rows, quality) {
  const { bands, unit } = certificationBands(rows, quality);
  if (!bands.length) return h("p", { class: "muted" }, "No per-frame certification.");
  const end = bands[bands.length - 1].x1 || 1, k = TIMELINE_WIDTH / end;
  const root = svg("svg", { id: "quality-timeline", viewBox: `0 0 ${TIMELINE_WIDTH} 24`,
                            preserveAspectRatio: "none", height: 24, role: "img" });
  const ordered = [...bands.filter((b) => b.status === "certified"),
                   ...bands.filter((b) => b.status !== "certified")];
  const at = (x) => (unit === "s" ? `${x.toFixed(1)} s` : `frame ${x}`);
  for (const b of ordered) {
    const rect = svg("rect", { x: b.x0 * k, y: 0, height: 24, fill: STATUS_COLORS[b.status]
      || STATUS_COLORS.lost, width: Math.max((b.x1 - b.x0) * k, MIN_BAND),
                               "data-status": b.status, "data-frames": `${b.f0}-${b.f1}` });
    const title = svg("title");
    title.textContent = `${b.status} ${at(b.x0)} – ${at(b.x1)}, frames ${b.f0}–${b.f1}`
      + (b.reason ? `: ${b.reason}` : "");
    rect.append(title);
    root.append(rect);
  }
  const counts = quality?.frames || {};
  return h("div", { class: "timeline" }, root,
    h("div", { class: "row", style: "justify-content:space-between" },
      h("small", { class: "muted" }, at(0)), h("small", { class: "muted" }, at(end))),
    h("div", { class: "legend", id: "quality-counts" }, Object.keys(STATUS_COLORS).map((s) =>
      h("span", {}, h("i", { style: `background:${STATUS_COLORS[s]}` }),
        `${s}: ${counts[s] ?? bands.filter((b) => b.status === s)
          .reduce((a, b) => a + b.f1 - b.f0 + 1, 0)}`))));
}

export async function runTrajectory(run, kind = "trajectory_tum") {
  if (!run.artifacts.some((a) => a.kind === kind)) return null;
  return parseTrajectory(await api.text(`/runs/${run.id}/artifacts/${kind}`));
}

// The SLAM trajectory of an evaluation, moved into the map frame by its alignment.
export async function evaluationTrajectory(evaluation) {
  const traj = parseTrajectory(await api.text(`/evaluations/${evaluation.id}/trajectory`));
  const align = evaluation.report?.trajectory?.alignment;
  return align?.matrix ? transformed(traj, align.matrix, align.scale ?? 1) : traj;
}

// The evaluation's association: time offset added to the estimate, largest pairing gap.
export function evaluationTiming(evaluation) {
  const assoc = evaluation.report?.trajectory?.association || {};
  return { offset: assoc.offset_s || 0, maxDt: assoc.max_diff_s || 0.02 };
}

export function topView(tracks, height = 420) {
  return plot({ equal: true, height, xLabel: "x [m]", yLabel: "y [m]", format: (v) => v.toFixed(2),
    series: tracks.flatMap((t) => (t.byStatus ? statusSeries(t.name, t.traj, t.byStatus)
      : [{ name: t.name, x: t.traj.x, y: t.traj.y, t: t.traj.t, dashed: t.dashed }])) });
}

// A trajectory's status per pose, from the diagnostics rows (matched by time; poses without
// a row have none); null when the rows carry no certification.
export function poseStatus(traj, rows) {
  if (!traj || !rows.some((r) => r.status)) return null;
  const framed = rows.filter((r) => r.frame >= 0 && r.status);
  const out = new Array(traj.t.length).fill("");
  let j = 0;
  for (let i = 0; i < traj.t.length; i++) {
    while (j + 1 < framed.length && framed[j + 1].t <= traj.t[i] + 1e-4) j++;
    if (framed.length && Math.abs(framed[j].t - traj.t[i]) < 1e-4) out[i] = framed[j].status;
  }
  return out;
}

// One top-view series per certification status, in the timeline's colours: each keeps the
// trajectory's points of its status (and the next one, so stretches join) and NaN elsewhere.
export function statusSeries(name, traj, status) {
  return Object.entries(STATUS_COLORS).filter(([s]) => status.includes(s)).map(([s, color]) => {
    const y = traj.y.map((v, i) => (status[i] === s || status[i - 1] === s ? v : NaN));
    return { name: `${name}: ${s}`, x: traj.x, y, t: traj.t, color, width: 3, status: s };
  });
}

// Consecutive frames with the same map factor mode and flagged axes become one band.
export function degeneracyBands(rows) {
  const bands = [];
  const t0 = rows.length ? rows[0].t : 0;
  for (const r of rows) {
    const mode = r.map_mode || "none", axes = String(r.flagged_axes || "");
    const t = r.t - t0, last = bands[bands.length - 1];
    if (last && last.mode === mode && last.axes === axes) last.x1 = t;
    else bands.push({ mode, axes, x0: t, x1: t, color: MODE_COLORS[mode] || "#f08c8c" });
  }
  for (const b of bands) {
    b.label = `map factor: ${b.mode}${b.axes ? `, weak axes: ${b.axes}` : ""}`;
  }
  return bands;
}

export function diagnosticsViews(text, quality = null) {
  const rows = parseCsv(text).filter((r) => r.frame >= 0);
  if (!rows.length) return [h("p", { class: "muted" }, "no diagnostics")];
  const t0 = rows[0].t, t = rows.map((r) => r.t - t0);
  const bands = degeneracyBands(rows);
  const cert = certificationBands(rows, quality);
  const strip = cert.unit === "s" ? cert.bands.map((b) => ({ x0: b.x0, x1: b.x1,
    status: b.status, color: STATUS_COLORS[b.status] || STATUS_COLORS.lost,
    label: `${b.status}, frames ${b.f0}–${b.f1}${b.reason ? `: ${b.reason}` : ""}` })) : [];
  const counts = {};
  for (const r of rows) counts[r.map_mode] = (counts[r.map_mode] || 0) + 1;
  const flagged = {};
  for (const r of rows) {
    if (r.flagged_axes) flagged[r.flagged_axes] = (flagged[r.flagged_axes] || 0) + 1;
  }
  const flaggedText = Object.entries(flagged).map(([axes, n]) => `${axes} on ${n}`).join(", ");
  const col = (name) => rows.map((r) => (typeof r[name] === "number" ? r[name] : NaN));
  return [
    h("h2", {}, "Degeneracy timeline"),
    h("p", { class: "muted", id: "mode-counts" }, Object.entries(counts).map(([m, n]) =>
      h("span", { style: `background:${MODE_COLORS[m] || "#f08c8c"};padding:1px 6px;`
                  + "margin-right:6px;border-radius:3px" }, `${m}: ${n}`)),
      flaggedText ? ` · weak axes (frames): ${flaggedText}` : ""),
    h("p", { class: "muted" }, "Bar along the top: the certification of each frame "
      + "(green certified, amber bridged, red lost)."),
    h("div", { id: "plot-degeneracy" }, plot({ bands, strip, height: 200, xLabel: "time [s]",
      yLabel: "kept rank / D_e", series: [
        { name: "kept rank", x: t, y: col("kept_rank") },
        { name: "D_e", x: t, y: col("d_e") }] })),
    h("h2", {}, "Map registration"),
    h("div", { id: "plot-fitness" }, plot({ bands, height: 200, xLabel: "time [s]",
      yLabel: "fitness / residual [m]", series: [
        { name: "fitness", x: t, y: col("fitness") },
        { name: "residual [m]", x: t, y: col("residual") }] })),
    h("div", { id: "plot-timing" }, plot({ height: 180, xLabel: "time [s]", yLabel: "ms",
      series: [{ name: "ms per frame", x: t, y: col("ms_total") }], format: (v) => v.toFixed(1) })),
  ];
}

const ape = (e) => e.report?.trajectory?.ape?.translation || {};
const rpe = (e, rel) => (e.report?.trajectory?.rpe?.[rel] || [])[0] || {};

// Which ground-truth poses a score used: "certified 110/120", or "all 120".
function groundTruthUsed(e) {
  const gt = e.report?.ground_truth;
  if (!gt) return "all";
  return gt.frames === "certified" ? `certified ${gt.poses}/${gt.total}` : `all ${gt.total}`;
}

export function evaluationTable(evaluations) {
  return table(["label", "ATE RMSE", "ATE mean", "ATE median", "ATE max", "RPE trans RMSE [m]",
                "RPE rot RMSE [deg]", "matched", "align", "ground truth"],
    evaluations.map((e) => [e.label || `#${e.id}`, numCell(fmt.cm(e.ate_rmse)),
      numCell(fmt.cm(ape(e).mean)), numCell(fmt.cm(ape(e).median)), numCell(fmt.cm(ape(e).max)),
      numCell(fmt.num(rpe(e, "translation").rmse, 4)),
      numCell(fmt.num(rpe(e, "rotation_angle_deg").rmse, 3)),
      numCell(e.report?.trajectory?.association?.matched ?? "–"),
      e.report?.trajectory?.alignment?.method || "–", groundTruthUsed(e)]));
}

// The ground-truth poses of certified frames (the diagnostics rows with status "certified"),
// the poses a score uses by default; null when the rows carry no status.
export function certifiedPoses(traj, rows) {
  if (!traj || !rows.some((r) => r.status)) return null;
  const stamps = rows.filter((r) => r.status === "certified").map((r) => r.t);
  const keep = [];
  let j = 0;
  for (let i = 0; i < traj.t.length; i++) {
    while (j + 1 < stamps.length && stamps[j] < traj.t[i] - 1e-4) j++;
    if (Math.abs(stamps[j] - traj.t[i]) < 1e-4) keep.push(i);
  }
  const pick = (v) => keep.map((i) => v[i]);
  return { t: pick(traj.t), x: pick(traj.x), y: pick(traj.y), z: pick(traj.z) };
}

// Position error over time of aligned SLAM trajectories against the ground truth, pairing each
// estimate pose with the nearest reference pose in time (within max_dt, after the time offset);
// a track's own `gt` (the poses its score used, e.g. the certified ones) replaces `gt`.
export function errorOverTime(gt, tracks, maxDt = 0.02) {
  const t0 = gt.t[0];
  const series = tracks.map(({ name, traj, offset = 0, gt: own }) => {
    const ref = own || gt, x = [], y = [];
    let j = 0;
    for (let i = 0; i < traj.t.length; i++) {
      const t = traj.t[i] + offset;
      while (j + 1 < ref.t.length && Math.abs(ref.t[j + 1] - t) <= Math.abs(ref.t[j] - t)) j++;
      if (!ref.t.length || Math.abs(ref.t[j] - t) > maxDt) continue;
      x.push(ref.t[j] - t0);
      y.push(Math.hypot(traj.x[i] - ref.x[j], traj.y[i] - ref.y[j], traj.z[i] - ref.z[j]));
    }
    return { name, x, y };
  });
  const summary = series.filter((e) => e.y.length).map((e) => `${e.name}: mean `
    + `${fmt.cm(e.y.reduce((a, v) => a + v, 0) / e.y.length)}, max ${fmt.cm(Math.max(...e.y))}`
    + ` (${e.y.length} poses)`);
  return h("div", {}, plot({ series, height: 200, xLabel: "time [s]",
                             yLabel: "position error [m]" }),
    h("p", { class: "muted error-summary" }, summary.join(" · ")));
}

export function evaluationBars(evaluations) {
  return bars({ unit: "m", items: evaluations.flatMap((e) => ["rmse", "mean", "median", "max"]
    .filter((k) => typeof ape(e)[k] === "number")
    .map((k) => ({ label: `${e.label || e.id} ${k}`, value: ape(e)[k] }))) });
}
