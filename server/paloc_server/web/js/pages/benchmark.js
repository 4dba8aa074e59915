// One benchmark: its sequences and score formula at a version, a submission form (a file per
// sequence or one zip), the leaderboard (best, latest or median of N per label; sortable,
// filterable, CSV/JSON export) and picking two submissions to compare.
import { api, request } from "../api.js";
import { emptyState, fmt, h, numCell, setTitle, showError, showInfo, table, timeEl }
  from "../ui.js";

const SORTS = { score: "score", ate_rmse: "ATE RMSE", rpe_rmse: "RPE RMSE",
                drift_pct: "drift %", coverage: "coverage", created: "newest", label: "label" };

async function download(path, filename) {
  const blob = await (await request("GET", path, { raw: true })).blob();
  const link = h("a", { href: URL.createObjectURL(blob), download: filename });
  document.body.append(link);
  link.click();
  link.remove();
}

function overview(suite) {
  const versions = h("select", { id: "suite-version", "aria-label": "version" },
    suite.versions.map((v) => h("option", { value: v.version,
      selected: v.version === suite.shown_version }, `v${v.version}: ${v.note}`)));
  versions.addEventListener("change", () => {
    location.hash = `#/benchmark/${suite.id}?version=${versions.value}`;
  });
  return h("div", { class: "card", id: "suite-overview" },
    h("h1", {}, suite.name, " ", h("small", { class: "muted" }, `v${suite.shown_version}`)),
    suite.description ? h("p", {}, suite.description) : null,
    h("dl", { class: "kv" },
      h("dt", {}, "score"), h("dd", { id: "suite-formula" }, suite.formula_text),
      h("dt", {}, "version"), h("dd", {}, versions),
      h("dt", {}, "quota"), h("dd", { id: "suite-quota" }, suite.quota_per_day
        ? `${suite.submissions_today} of ${suite.quota_per_day} submissions used in 24 h`
        : "none")),
    table(["sequence", "ground truth"], suite.sequences.map((s) => [s.name,
      s.hidden ? h("span", { class: "verdict unrated" },
        s.run_id ? h("a", { href: `#/run/${s.run_id}` }, `hidden · run #${s.run_id}`) : "hidden")
        : h("a", { href: `#/run/${s.run_id}` }, `run #${s.run_id}`)]), { label: "sequences" }));
}

// What a submission must be and what the scorer does with it (docs/api.md#submissions).
function submissionSpec(suite) {
  const p = suite.params || {};
  const align = p.align || "se3";
  return "Formats: TUM (t x y z qx qy qz qw, seconds), EuRoC CSV (t[ns], p, q_wxyz) or KITTI. "
    + "Poses of the rig's IMU, stamped in the bag's clock; each ground-truth pose is paired "
    + `with the nearest pose within ${p.t_max_diff ?? 0.02} s. Alignment: ${align}`
    + (align === "none" ? " (poses in the prior map's frame)." : " (any world frame).")
    + " The plots show trajectories after this alignment.";
}

function submitForm(suite, onDone) {
  const files = h("input", { type: "file", id: "submit-files", multiple: true,
                             accept: ".tum,.txt,.csv,.kitti,.zip" });
  const label = h("input", { id: "submit-label", placeholder: "method name" });
  const go = h("button", { type: "submit", id: "submit-go" }, "Submit");
  const form = h("form", { class: "card", id: "suite-submit-form" },
    h("h2", {}, "Submit"),
    h("p", { class: "muted" }, "One trajectory per sequence named by it (",
      suite.sequences.map((s) => `${s.name}.tum`).join(", "), "), or one zip of them."),
    h("p", { class: "muted", id: "submit-spec" }, submissionSpec(suite)),
    h("div", { class: "row" }, files, label, go));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = new FormData();
    for (const file of files.files) body.append("files", file, file.name);
    body.append("label", label.value);
    go.disabled = true;
    try {
      const result = await api.post(`/suites/${suite.id}/submissions`, body);
      showInfo(`Submission ${result.id} scored ${fmt.num(result.score, 2)}`
        + ` (ATE ${fmt.cm(result.ate_rmse)}, coverage ${fmt.pct(result.coverage)})`);
      await onDone();
    } catch (error) { showError(error); } finally { go.disabled = false; }
  });
  return form;
}

function boardControls(suite, state, redraw) {
  const select = (id, label, options, key) => {
    const el = h("select", { id, "aria-label": label }, Object.entries(options).map(([v, text]) =>
      h("option", { value: v, selected: state[key] === v }, text)));
    el.addEventListener("change", () => { state[key] = el.value; redraw(); });
    return h("label", { class: "inline" }, `${label} `, el);
  };
  const filter = h("input", { id: "lb-label", placeholder: "filter by label", value: state.label });
  filter.addEventListener("input", () => { state.label = filter.value; redraw(); });
  const n = h("input", { id: "lb-n", type: "number", min: 1, max: 100, value: state.n, size: 3 });
  n.addEventListener("change", () => { state.n = n.value; redraw(); });
  const sequences = { "": "overall" };
  for (const s of suite.sequences) sequences[s.name] = s.name;
  return h("div", { class: "row", id: "lb-controls" },
    select("lb-aggregate", "per label", { best: "best", latest: "latest",
                                          median: "median of latest N" }, "aggregate"),
    h("label", { class: "inline" }, "N ", n),
    select("lb-sequence", "sequence", sequences, "sequence"),
    select("lb-sort", "sort by", SORTS, "sort"), filter,
    h("button", { type: "button", class: "secondary", id: "lb-csv",
      onclick: () => download(boardPath(suite, state, "csv"), `${suite.name}.csv`)
        .catch(showError) }, "CSV"),
    h("button", { type: "button", class: "secondary", id: "lb-json",
      onclick: () => download(boardPath(suite, state, "json"), `${suite.name}.json`)
        .catch(showError) }, "JSON"));
}

function boardPath(suite, state, format) {
  const query = new URLSearchParams({ version: suite.shown_version, aggregate: state.aggregate,
    n: state.n, sort: state.sort, reverse: state.reverse, format });
  if (state.sequence) query.set("sequence", state.sequence);
  if (state.label) query.set("label", state.label);
  return `/suites/${suite.id}/leaderboard?${query}`;
}

function boardTable(rows, state, redraw) {
  const sortable = (key, text) => h("a", { href: "javascript:void 0", "data-sort": key,
    onclick: () => { state.reverse = state.sort === key ? !state.reverse : false;
                     state.sort = key; redraw(); } },
    text, state.sort === key ? (state.reverse ? " ▲" : " ▼") : "");
  if (!rows.length) return emptyState("No submissions scored against this version yet.");
  return table(["rank", sortable("label", "label"), "user", "submissions",
                sortable("score", "score"),
                sortable("ate_rmse", "ATE RMSE"), sortable("rpe_rmse", "RPE RMSE"),
                sortable("drift_pct", "drift"), sortable("coverage", "coverage"),
                sortable("created", "submitted")],
    rows.map((r) => [r.rank, r.label, r.username, r.submissions, numCell(fmt.num(r.score, 2)),
      numCell(fmt.cm(r.ate_rmse)), numCell(fmt.cm(r.rpe_rmse)),
      numCell(r.drift_pct === null ? "–" : `${fmt.num(r.drift_pct, 2)} %`),
      numCell(fmt.pct(r.coverage)), timeEl(r.created_at)]), { label: "leaderboard" });
}

function submissionsCard(suite, submissions) {
  const chosen = new Set();
  const compare = h("button", { type: "button", class: "secondary", id: "compare-submissions",
    onclick: () => {
      if (chosen.size !== 2) { showError("select exactly two submissions to compare"); return; }
      const [a, b] = [...chosen];
      location.hash = `#/benchmark-compare/${suite.id}?a=${a}&b=${b}`
        + `&version=${suite.shown_version}`;
    } }, "Compare selected");
  const check = (id) => {
    const el = h("input", { type: "checkbox", "data-submission": id });
    el.addEventListener("change", () => (el.checked ? chosen.add(id) : chosen.delete(id)));
    return el;
  };
  return h("div", { class: "card", id: "suite-submissions" },
    h("div", { class: "row" }, h("h2", { style: "flex:1" }, "Submissions"), compare),
    submissions.length ? table(["", "submission", "label", "user", "score", "ATE RMSE",
                                "coverage", "evaluator", "submitted"],
      submissions.map((s) => [check(s.id), `#${s.id}`, s.label, s.username,
        numCell(fmt.num(s.score, 2)), numCell(fmt.cm(s.ate_rmse)), numCell(fmt.pct(s.coverage)),
        s.evaluator_version || "–", timeEl(s.created_at)]), { label: "submissions" })
      : emptyState("None yet."));
}

export async function render(main, { id, query }) {
  const version = query.get("version");
  const suite = await api.get(`/suites/${id}${version ? `?version=${version}` : ""}`);
  setTitle(`Benchmark ${suite.name}`);
  const state = { aggregate: "best", n: 3, sequence: "", sort: "score", reverse: false,
                  label: "" };
  const boardBox = h("div", { id: "leaderboard" });
  const controlsBox = h("div");
  const subsBox = h("div");
  const redraw = async () => {
    try {
      const rows = await api.get(boardPath(suite, state, "json"));
      boardBox.replaceChildren(boardTable(rows, state, redraw));
      controlsBox.querySelector("#lb-sort").value = state.sort; // a header click sorts too
    } catch (error) { showError(error); }
  };
  controlsBox.append(boardControls(suite, state, redraw));
  const refresh = async () => {
    const submissions = await api.get(`/suites/${id}/submissions?version=${suite.shown_version}`);
    subsBox.replaceChildren(submissionsCard(suite, submissions));
    Object.assign(suite, await api.get(`/suites/${id}?version=${suite.shown_version}`));
    main.querySelector("#suite-quota").textContent = suite.quota_per_day
      ? `${suite.submissions_today} of ${suite.quota_per_day} submissions used in 24 h` : "none";
    await redraw();
  };
  main.append(overview(suite), submitForm(suite, refresh),
    h("div", { class: "card" }, h("h2", {}, "Leaderboard"), controlsBox, boardBox), subsBox);
  await refresh();
}
