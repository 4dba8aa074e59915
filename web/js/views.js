// Result views shared by the run and compare pages: trajectory top views, the diagnostics
// time series with the map factor's degeneracy timeline, and evaluation metric tables.
import { api } from "./api.js";
import { parseCsv, parseTrajectory, transformed } from "./parse.js";
import { bars, plot } from "./plot.js";
import { fmt, h, numCell, table } from "./ui.js";

export const MODE_COLORS = { full: "#c9ecd3", partial: "#f6c667", skipped: "#f08c8c",
                             scan_skipped: "#c7ccd6", disabled: "#c7ccd6" };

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
    series: tracks.map((t) => ({ name: t.name, x: t.traj.x, y: t.traj.y, t: t.traj.t,
                                 dashed: t.dashed })) });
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

export function diagnosticsViews(text) {
  const rows = parseCsv(text).filter((r) => r.frame >= 0);
  if (!rows.length) return [h("p", { class: "muted" }, "no diagnostics")];
  const t0 = rows[0].t, t = rows.map((r) => r.t - t0);
  const bands = degeneracyBands(rows);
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
    h("div", { id: "plot-degeneracy" }, plot({ bands, height: 200, xLabel: "time [s]",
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

export function evaluationTable(evaluations) {
  return table(["label", "ATE RMSE", "ATE mean", "ATE median", "ATE max", "RPE trans RMSE [m]",
                "RPE rot RMSE [deg]", "matched", "align"],
    evaluations.map((e) => [e.label || `#${e.id}`, numCell(fmt.cm(e.ate_rmse)),
      numCell(fmt.cm(ape(e).mean)), numCell(fmt.cm(ape(e).median)), numCell(fmt.cm(ape(e).max)),
      numCell(fmt.num(rpe(e, "translation").rmse, 4)),
      numCell(fmt.num(rpe(e, "rotation_angle_deg").rmse, 3)),
      numCell(e.report?.trajectory?.association?.matched ?? "–"),
      e.report?.trajectory?.alignment?.method || "–"]));
}

// Position error over time of aligned SLAM trajectories against the ground truth, pairing each
// estimate pose with the nearest reference pose in time (within max_dt, after the time offset).
export function errorOverTime(gt, tracks, maxDt = 0.02) {
  const t0 = gt.t[0];
  const series = tracks.map(({ name, traj, offset = 0 }) => {
    const x = [], y = [];
    let j = 0;
    for (let i = 0; i < traj.t.length; i++) {
      const t = traj.t[i] + offset;
      while (j + 1 < gt.t.length && Math.abs(gt.t[j + 1] - t) <= Math.abs(gt.t[j] - t)) j++;
      if (Math.abs(gt.t[j] - t) > maxDt) continue;
      x.push(gt.t[j] - t0);
      y.push(Math.hypot(traj.x[i] - gt.x[j], traj.y[i] - gt.y[j], traj.z[i] - gt.z[j]));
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
