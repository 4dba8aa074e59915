// One run: live state and progress, the quality verdict and the certification timeline,
// metrics, evaluations (and scoring a SLAM trajectory), trajectory top view, diagnostics plots
// with the degeneracy timeline, logs, downloads, viewer.
import { api, authHeaders } from "../api.js";
import { emptyState, fmt, h, numCell, runProgress, setTitle, showError, showInfo, stateBadge,
         table, timeEl, verdictBadge, verdictOf } from "../ui.js";
import { certificationTimeline, certifiedPoses, diagnosticsViews, errorOverTime, evaluationBars,
         evaluationTable, evaluationTiming, evaluationTrajectory, poseStatus, runTrajectory,
         topView } from "../views.js";
import { parseCsv } from "../parse.js";
import { watchRuns } from "../events.js";

const FINAL = ["succeeded", "failed", "cancelled"];

function header(run, names) {
  const cancel = h("button", { class: "secondary", id: "run-cancel", onclick: async () => {
    try { await api.post(`/runs/${run.id}/cancel`); } catch (error) { showError(error); }
  } }, "Cancel");
  return h("div", { class: "card", id: "run-status", "data-state": run.state },
    h("div", { class: "row" }, h("h1", { style: "flex:1" }, `Run #${run.id} `,
      stateBadge(run), verdictBadge(run, { big: true })),
      FINAL.includes(run.state) ? null : cancel),
    verdictSummary(run),
    runProgress(run),
    h("dl", { class: "kv" },
      h("dt", {}, "sequence"), h("dd", {}, `#${run.sequence_id} ${names.sequence || ""}`),
      h("dt", {}, "map"), h("dd", {}, `#${run.map_id} ${names.map || ""}`),
      h("dt", {}, "preset"), h("dd", {}, run.preset || "engine defaults"),
      h("dt", {}, "attempt"), h("dd", {}, `${run.attempt} of ${run.max_attempts}`),
      h("dt", {}, "worker"), h("dd", {}, run.worker || "–"),
      h("dt", {}, "started / finished"),
      h("dd", {}, timeEl(run.started_at), " / ", timeEl(run.finished_at))),
    run.error ? h("p", { class: "error", id: "run-error" }, `Failed: ${run.error}`) : null);
}

const VERDICT_TEXT = {
  pass: "Certified ground truth: the run meets its quality thresholds.",
  degraded: "Degraded ground truth: trust only the certified stretches below.",
  fail: "Failed quality check: this run is not ground truth.",
  unrated: "No quality verdict: the engine did not certify any frame of this run.",
};

// The verdict first: what it means, certified coverage, longest uncertified gap, the reasons.
function verdictSummary(run) {
  const verdict = verdictOf(run);
  if (!verdict) return null;
  const q = run.quality || {};
  const reasons = [...(q.ended_early ? [`the run ended early: ${q.ended_early}`] : []),
                   ...(q.reasons || []).filter((r) => r !== q.ended_early)];
  return h("div", { class: `quality ${verdict}`, id: "run-verdict", "data-verdict": verdict },
    h("strong", {}, VERDICT_TEXT[verdict]),
    run.quality ? h("dl", { class: "kv" },
      h("dt", {}, "certified coverage"),
      h("dd", { id: "verdict-coverage" }, `${fmt.pct(q.certified_coverage)} of frames `
        + `(pass needs ${fmt.pct(q.thresholds?.pass_coverage)})`),
      h("dt", {}, "longest uncertified gap"),
      h("dd", { id: "verdict-gap" }, `${fmt.num(q.longest_gap_s, 1)} s (pass allows `
        + `${fmt.num(q.thresholds?.pass_max_gap_s, 1)} s)`),
      h("dt", {}, "frames"),
      h("dd", {}, `${q.frames?.certified ?? 0} certified, ${q.frames?.bridged ?? 0} bridged, `
        + `${q.frames?.lost ?? 0} lost`)) : null,
    reasons.length ? h("ul", { id: "verdict-reasons" }, reasons.map((r) => h("li", {}, r)))
      : null);
}

function metrics(report) {
  const timing = report.timing || {};
  const mf = report.map_factor || {};
  const rows = [
    ["frames", report.frames],
    ["map factor full / partial / skipped", `${mf.full ?? 0} / ${mf.partial ?? 0} / `
      + `${(mf.skipped ?? 0) + (mf.scan_skipped ?? 0)}`],
    ["total time", fmt.secs(timing.total_s)],
    ["per frame", timing.per_frame_ms ? `${fmt.num(timing.per_frame_ms.ms_total, 1)} ms` : "–"],
    ["peak memory", timing.peak_rss_mb ? `${timing.peak_rss_mb.toFixed(0)} MB` : "–"],
    ["config hash", report.config_hash || "–"],
  ];
  return h("div", {}, table(["metric", "value"], rows.map(([k, v]) => [k, numCell(v ?? "–")])),
    (report.warnings || []).map((w) => h("p", { class: "error" }, `warning: ${w}`)));
}

// Downloads carry the token, so they are fetched and handed to the browser as a blob.
async function download(run, artifact) {
  try {
    const response = await fetch(`/api/v1/runs/${run.id}/artifacts/${artifact.kind}`,
                                 { headers: authHeaders() });
    if (!response.ok) throw new Error(`${artifact.filename}: ${response.status}`);
    const url = URL.createObjectURL(await response.blob());
    h("a", { href: url, download: artifact.filename }).click();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  } catch (error) { showError(error); }
}

function downloads(run) {
  if (!run.artifacts.length) return emptyState("This run has no outputs.");
  return table(["output", "file", "size", "sha256"], run.artifacts.map((a) => [
    a.kind, h("a", { href: "#", onclick: (e) => { e.preventDefault(); download(run, a); } },
      a.filename), numCell(fmt.bytes(a.size)), h("code", {}, a.sha256.slice(0, 12))]));
}

// The ground truth at any rate, in the IMU's or the LiDAR's frame, in the format a lab reads:
// between LiDAR frames by the IMU's motion, each pose with its sigma and certification.
function exportForm(run) {
  const rate = h("input", { id: "export-rate", type: "number", min: "1", max: "2000", step: "any",
    value: "200" });
  const frame = h("select", { id: "export-frame" },
    ["imu", "lidar"].map((f) => h("option", { value: f }, f)));
  const format = h("select", { id: "export-format" }, [["csv", "CSV with sigmas and flags"],
    ["tum", "TUM"], ["euroc", "EuRoC CSV"], ["kitti", "KITTI + times (zip)"],
    ["bag", "ROS1 bag"], ["mcap", "MCAP (zip)"]].map(([v, t]) => h("option", { value: v }, t)));
  const form = h("form", { class: "row", id: "export-form" },
    h("div", {}, h("label", {}, "rate (Hz)"), rate), h("div", {}, h("label", {}, "frame"), frame),
    h("div", {}, h("label", {}, "format"), format),
    h("button", { type: "submit" }, "Download ground truth"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const query = new URLSearchParams({ rate: rate.value, frame: frame.value,
      format: format.value });
    try {
      const response = await fetch(`/api/v1/runs/${run.id}/trajectory?${query}`,
                                   { headers: authHeaders() });
      if (!response.ok) throw new Error((await response.json()).detail);
      const name = /filename="?([^";]+)"?/.exec(response.headers.get("content-disposition")
        || "")?.[1] || `run${run.id}_ground_truth.${format.value}`;
      const url = URL.createObjectURL(await response.blob());
      h("a", { href: url, download: name }).click();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    } catch (error) { showError(error); }
  });
  return h("div", {}, h("p", { class: "muted" }, "Poses at any rate: between LiDAR frames by "
    + "the IMU's motion; a pose in an uncertified span is flagged in every format."), form);
}

// The certificate is one self-contained page: opened from a blob (the request carries the
// token), printed from the browser for the PDF.
function certificateLink(run) {
  const link = h("a", { href: "#", id: "certificate-link" }, "Open the certificate");
  link.addEventListener("click", async (event) => {
    event.preventDefault();
    try {
      const html = await api.text(`/runs/${run.id}/certificate`);
      window.open(URL.createObjectURL(new Blob([html], { type: "text/html" })), "_blank");
    } catch (error) { showError(error); }
  });
  return h("p", {}, link, h("span", { class: "muted" }, " (verdict, certification, sigma, "
    + "inputs' sha256, engine version and thresholds on one page to publish; print it for a "
    + "PDF)"));
}

function viewerLink(run) {
  const live = !FINAL.includes(run.state); // the live scene follows the run as it is computed
  if (!live && !run.artifacts.some((a) => a.kind === "viewer_scene")) {
    return h("p", { class: "muted" }, "No 3D scene was recorded for this run.");
  }
  const link = h("a", { id: live ? "live-viewer-link" : "viewer-link", target: "_blank",
    href: "#" }, live ? "Follow the run in the 3D viewer" : "Open the 3D viewer");
  let expires = 0;
  const refresh = async () => {
    const answer = await api.get(`/runs/${run.id}/viewer`);
    link.href = answer.viewer_url;
    expires = answer.expires * 1000;
  };
  link.addEventListener("click", async (event) => {
    if (Date.now() < expires - 60000) return;
    event.preventDefault();
    try { await refresh(); window.open(link.href, "_blank"); } catch (error) { showError(error); }
  });
  refresh().catch(showError);
  return h("p", {}, link, h("span", { class: "muted" }, live
    ? " (live: the trajectory grows as frames are tracked; the final scene opens when the run "
      + "has finished)"
    : " (playback of the run: prior map, trajectory, degenerate frames)"));
}

function scoreForm(run, onDone) {
  const file = h("input", { type: "file", id: "score-file", required: true });
  const label = h("input", { id: "score-label", placeholder: "label, e.g. fast-lio2" });
  const align = h("select", { id: "score-align" },
    ["se3", "sim3", "origin", "none"].map((a) => h("option", { value: a }, a)));
  const form = h("form", { class: "row", id: "score-form" }, h("div", {},
    h("label", {}, "SLAM trajectory (TUM, KITTI, EuRoC)"), file),
    h("div", {}, h("label", {}, "label"), label), h("div", {}, h("label", {}, "alignment"), align),
    h("button", { type: "submit" }, "Score"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = new FormData();
    body.append("trajectory", file.files[0]);
    body.append("label", label.value);
    body.append("params", JSON.stringify({ align: align.value }));
    try {
      await api.post(`/runs/${run.id}/evaluations`, body);
      showInfo("evaluation added");
      await onDone();
    } catch (error) { showError(error); }
  });
  return form;
}

// A simulated sequence (the demo) has the simulator's exact ground truth: the run's ATE
// against it, computed by the service's evaluator with no alignment.
function fmtLength(m) {
  return m < 1 ? `${(m * 1000).toFixed(1)} mm` : `${m.toFixed(3)} m`;
}

async function simulatorAte(run) {
  try {
    const ate = await api.get(`/runs/${run.id}/simulator-truth`);
    return h("div", { class: "card", id: "simulator-ate", "data-rmse-m": ate.rmse_m,
      "data-max-m": ate.max_m },
      h("strong", {}, `ATE vs simulator ground truth: ${fmtLength(ate.rmse_m)} `
        + `(max ${fmtLength(ate.max_m)})`),
      h("span", { class: "muted" }, ` · RMSE over ${ate.poses} of ${ate.estimate_poses} poses, `
        + "no alignment: the simulator's exact body poses at the scan stamps"));
  } catch (error) {
    return h("p", { class: "error", id: "simulator-ate" },
      `ATE vs simulator ground truth: ${error.message}`);
  }
}

async function results(run, box, names = {}) {
  const [report, traj, odom, diag, evaluations] = await Promise.all([
    api.text(`/runs/${run.id}/artifacts/report`).then(JSON.parse).catch(() => ({})),
    runTrajectory(run), runTrajectory(run, "odometry_tum"),
    run.artifacts.some((a) => a.kind === "diagnostics")
      ? api.text(`/runs/${run.id}/artifacts/diagnostics`) : "",
    api.get(`/runs/${run.id}/evaluations`)]);
  const rows = diag ? parseCsv(diag) : [];
  const certified = certifiedPoses(traj, rows);
  const slam = await Promise.all(evaluations.map(async (e) =>
    ({ name: e.label || `evaluation ${e.id}`, traj: await evaluationTrajectory(e),
       dashed: true, ...evaluationTiming(e),
       gt: e.report?.ground_truth?.frames === "certified" ? certified : null })));
  const truth = names.truth ? await simulatorAte(run) : null;
  const status = poseStatus(traj, rows);
  const tracks = [{ name: "ground truth", traj, byStatus: status },
    ...(odom ? [{ name: "odometry", traj: odom }] : []), ...slam].filter((t) => t.traj);
  const evalBox = h("div", { id: "evaluations" }, evaluations.length
    ? [evaluationTable(evaluations), evaluationBars(evaluations), traj ? h("div",
      { id: "plot-error" }, h("h2", {}, "Position error over time (after alignment)"),
      errorOverTime(traj, slam, Math.max(...slam.map((t) => t.maxDt)))) : null]
    : emptyState("No SLAM trajectory scored against this run yet: score one below."));
  box.replaceChildren(...(truth ? [truth] : []),
    h("div", { class: "card", id: "certification" }, h("h2", {}, "Certification timeline"),
      certificationTimeline(rows, run.quality)),
    h("div", { class: "grid2" },
      h("div", { class: "card", id: "metrics" }, h("h2", {}, "Metrics"), metrics(report),
        h("h2", {}, "3D viewer"), viewerLink(run), h("h2", {}, "Certificate"),
        certificateLink(run)),
      h("div", { class: "card", id: "plot-top" }, h("h2", {}, "Top view"),
        status ? h("p", { class: "muted" }, "The ground truth in the certification's colours.")
          : null, topView(tracks))),
    h("div", { class: "card" }, h("h2", {}, "Evaluations"), evalBox,
      scoreForm(run, () => results(run, box, names))),
    h("div", { class: "card", id: "diagnostics" }, diagnosticsViews(diag, run.quality)),
    h("div", { class: "card", id: "downloads" }, h("h2", {}, "Downloads"), downloads(run),
      h("h2", {}, "Ground truth at any rate"), exportForm(run)));
}

export async function render(main, { id }) {
  const top = h("div", {}), resultBox = h("div", { id: "results" });
  const logs = h("pre", { class: "log", id: "run-log" });
  main.append(top, resultBox, h("div", { class: "card" }, h("h2", {}, "Log"), logs));
  let shown = false, stop = () => {};
  const first = await api.get(`/runs/${id}`);
  const names = await Promise.all([api.get(`/sequences/${first.sequence_id}`),
    api.get(`/maps/${first.map_id}`)]).then(([s, m]) => ({ sequence: s.name, map: m.name,
      truth: Boolean(s.info?.simulator_ground_truth) }))
    .catch(() => ({})); // a run shared without its sequence and map: ids only
  const update = async (run) => {
    top.replaceChildren(header(run, names));
    if (run.ground_truth_hidden) { // its poses, outputs, log and plots are not published
      stop();
      resultBox.replaceChildren(h("div", { class: "card", id: "hidden-truth" },
        h("h2", {}, "Hidden ground truth"), h("p", {}, `This run is the hidden ground truth of `
          + `benchmark ${run.ground_truth_hidden}: submit to the benchmark to be scored `
          + "against it. Its trajectory, outputs, log and plots are not shown.")));
      logs.textContent = "(not shown)";
      return;
    }
    const verdict = verdictOf(run);
    setTitle(`Run #${run.id} · ${verdict && verdict !== "unrated" ? verdict : run.state}`);
    if (run.attempt > 0) {
      logs.textContent = (await api.text(`/runs/${id}/logs`).catch(() => ""))
        || "(the engine wrote nothing to its log)";
    }
    if (FINAL.includes(run.state)) {
      stop();
      if (run.state === "succeeded" && !shown) {
        shown = true;
        resultBox.replaceChildren(h("p", { class: "loading muted", role: "status" },
          "Loading the results…"));
        await results(run, resultBox, names);
      }
    }
  };
  await update(first);
  if (!FINAL.includes(first.state)) {
    if (!first.ground_truth_hidden) {
      resultBox.replaceChildren(h("div", { class: "card", id: "live-viewer" },
        h("h2", {}, "3D viewer"), viewerLink(first)));
    }
    stop = watchRuns(update, { runId: id });
  }
  return () => stop();
}
