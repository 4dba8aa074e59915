// Compare runs of one sequence and the SLAM trajectories scored against them: overlaid top
// views, each run against the first (no alignment), the evaluations and the leaderboard.
import { api } from "../api.js";
import { emptyState, fmt, h, numCell, showError, stateBadge, table, verdictBadge }
  from "../ui.js";
import { evaluationTable, evaluationTrajectory, runTrajectory, topView } from "../views.js";

function picker(runs, chosen) {
  const boxes = runs.map((r) => h("label", { style: "display:inline-block;margin-right:14px" },
    h("input", { type: "checkbox", value: r.id, checked: chosen.includes(r.id) }),
    ` #${r.id} `, stateBadge(r), " ", verdictBadge(r), ` ${r.preset || "default"}`));
  const go = h("button", { id: "compare-go" }, "Compare");
  go.addEventListener("click", () => {
    const ids = boxes.map((b) => b.querySelector("input")).filter((i) => i.checked)
      .map((i) => i.value);
    if (ids.length < 2) { showError("select two or more runs"); return; }
    location.hash = `#/compare?ids=${ids.join(",")}`;
  });
  return h("div", { class: "card", id: "compare-picker" },
    h("h2", {}, "Runs of this sequence"), boxes.length ? boxes : "none", h("p", {}, go));
}

async function sequencePicker(main) {
  const sequences = await api.get("/sequences");
  main.append(h("div", { class: "card" }, h("h2", {}, "Pick a sequence"),
    sequences.length ? table(["id", "name"], sequences.map((s) =>
      [s.id, h("a", { href: `#/compare?sequence=${s.id}` }, s.name)]))
      : emptyState("No sequences yet.", h("a", { href: "#/data" }, "Upload one"), ".")));
}

function differences(comparison) {
  return table(["run", "against run", "APE RMSE (no alignment)", "RPE trans RMSE [m]", "note"],
    comparison.differences.map((d) => [`#${d.run_id}`, `#${d.reference_run_id}`,
      numCell(fmt.cm(d.ape_translation_rmse_m)), numCell(fmt.num(d.rpe_translation_rmse_m, 4)),
      h("span", { class: "error" }, d.error || "")]));
}

function leaderboard(entries) {
  return entries.length ? table(["rank", "label", "ATE RMSE", "RPE trans RMSE [m]", "run",
                                  "ground truth"],
    entries.map((e) => [e.rank, e.label, numCell(fmt.cm(e.ate_rmse)),
      numCell(fmt.num(e.rpe_translation_rmse, 4)), h("a", { href: `#/run/${e.run_id}` },
        `#${e.run_id}`), verdictBadge({ state: "succeeded",
        quality: e.ground_truth_verdict ? { verdict: e.ground_truth_verdict } : null })]))
    : h("p", { class: "muted" }, "No evaluations on this sequence yet.");
}

export async function render(main, { query }) {
  const ids = (query.get("ids") || "").split(",").filter(Boolean).map(Number);
  let sequenceId = Number(query.get("sequence")) || null;
  main.append(h("h1", {}, "Compare"));
  if (!ids.length && !sequenceId) { await sequencePicker(main); return; }
  const chosen = await Promise.all(ids.map((i) => api.get(`/runs/${i}`)));
  sequenceId = sequenceId || chosen[0].sequence_id;
  if (chosen.some((r) => r.sequence_id !== sequenceId)) {
    showError("these runs are of different sequences; comparing their trajectories is "
      + "meaningless. Pick runs of one sequence below.");
  }
  const [runs, board] = await Promise.all([api.get(`/runs?sequence_id=${sequenceId}`),
    api.get(`/sequences/${sequenceId}/leaderboard`)]);
  main.append(h("p", { class: "muted" }, `Sequence #${sequenceId}`), picker(runs, ids));
  if (chosen.length >= 2) {
    const same = chosen.filter((r) => r.sequence_id === sequenceId);
    const [comparison, evaluations] = await Promise.all([
      same.length >= 2 ? api.get(`/runs/compare?${same.map((r) => `ids=${r.id}`).join("&")}`)
        : null,
      Promise.all(same.map((r) => api.get(`/runs/${r.id}/evaluations`))).then((l) => l.flat())]);
    const tracks = [
      ...await Promise.all(same.map(async (r) => ({ name: `run #${r.id}`,
                                                   traj: await runTrajectory(r) }))),
      ...await Promise.all(evaluations.map(async (e) => ({ dashed: true,
        name: `${e.label || `evaluation ${e.id}`} (on #${e.run_id})`,
        traj: await evaluationTrajectory(e).catch(() => null) }))),
    ].filter((t) => t.traj);
    main.append(
      h("div", { class: "card", id: "compare-top" }, h("h2", {}, "Top view"), topView(tracks, 480)),
      h("div", { class: "card", id: "compare-metrics" },
        h("h2", {}, `Runs against run #${same[0].id}`),
        comparison ? differences(comparison) : "–"),
      h("div", { class: "card", id: "compare-evaluations" }, h("h2", {}, "SLAM trajectories"),
        evaluations.length ? evaluationTable(evaluations)
          : h("p", { class: "muted" }, "none scored against these runs")));
  }
  main.append(h("div", { class: "card", id: "leaderboard" }, h("h2", {}, "Leaderboard"),
    leaderboard(board)));
}
