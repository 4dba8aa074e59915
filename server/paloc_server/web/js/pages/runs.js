// All visible runs with live state and progress (pushed by the run event stream).
import { api } from "../api.js";
import { watchRuns } from "../events.js";
import { emptyState, fmt, h, runProgress, showError, stateBadge, table, timeEl, verdictBadge,
         verdictOf } from "../ui.js";

const LIMIT = 200; // as many as the event stream watches
const REDRAW_MS = 100; // a burst of events (every run on connect) is drawn once

// The verdict badge and the certified coverage of a succeeded run.
function verdictCell(run) {
  const badge = verdictBadge(run);
  if (!badge) return "–";
  const coverage = run.quality ? ` ${fmt.pct(run.quality.certified_coverage)}` : "";
  return h("span", { class: "verdict-cell" }, badge, h("small", { class: "muted" }, coverage));
}

export async function render(main) {
  const box = h("div", { class: "card", id: "runs" });
  const compareButton = h("button", { id: "compare-selected", class: "secondary" },
    "Compare selected");
  main.append(h("div", { class: "row" }, h("h1", { style: "flex:1" }, "Runs"),
    h("a", { href: "#/new" }, h("button", {}, "New run")), compareButton), box);
  const selected = new Set();
  compareButton.addEventListener("click", () => {
    if (selected.size < 2) { showError("select two or more runs to compare"); return; }
    location.hash = `#/compare?ids=${[...selected].join(",")}`;
  });

  const runs = new Map();
  let seq = {}, map = {}, timer = null;
  async function loadNames() {
    const [sequences, maps] = await Promise.all([api.get("/sequences"), api.get("/maps")]);
    const names = (items) => Object.fromEntries(items.map((r) => [r.id, r.name]));
    seq = names(sequences);
    map = names(maps);
  }
  const check = (id) => {
    const el = h("input", { type: "checkbox", "data-run": id, checked: selected.has(id) });
    el.addEventListener("change", () => (el.checked ? selected.add(id) : selected.delete(id)));
    return el;
  };
  function draw() {
    timer = null;
    const rows = [...runs.values()].sort((a, b) => b.id - a.id).slice(0, LIMIT);
    box.replaceChildren(rows.length ? table(
      ["", "run", "sequence", "map", "preset", "state", "verdict", "progress", "created",
       "error"],
      rows.map((r) => [check(r.id), h("a", { href: `#/run/${r.id}` }, `#${r.id}`),
        h("a", { href: `#/compare?sequence=${r.sequence_id}`, title: "compare runs of it" },
          seq[r.sequence_id] || `#${r.sequence_id}`), map[r.map_id] || `#${r.map_id}`,
        r.preset || "default", stateBadge(r), verdictCell(r), runProgress(r),
        timeEl(r.created_at), h("span", { class: "error" }, r.error || "")]),
      { href: (i) => `#/run/${rows[i].id}`, label: "runs" })
      : emptyState("No runs yet.", h("a", { href: "#/data" }, "Upload a sequence and a map"),
        ", then ", h("a", { href: "#/new" }, "start a run"), "."));
    box.querySelectorAll("tbody tr").forEach((tr, i) => {
      tr.dataset.run = rows[i].id;
      tr.dataset.state = rows[i].state;
      tr.dataset.stage = rows[i].progress?.stage || "";
      tr.dataset.verdict = verdictOf(rows[i]) || "";
    });
  }
  await loadNames();
  for (const run of await api.get(`/runs?limit=${LIMIT}`)) runs.set(run.id, run);
  draw();
  return watchRuns(async (run) => {
    runs.set(run.id, run);
    if (!(run.sequence_id in seq) || !(run.map_id in map)) await loadNames();
    timer = timer || setTimeout(draw, REDRAW_MS);
  });
}
