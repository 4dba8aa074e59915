// Benchmarks: every suite, and a form that makes one from succeeded runs you own (one
// designated run per sequence, each ground truth public or hidden).
import { api } from "../api.js";
import { emptyState, h, showError, table, timeEl } from "../ui.js";

function sequenceRow(runs, index) {
  return h("div", { class: "row suite-seq" },
    h("input", { class: "suite-seq-name", value: `seq${index + 1}`, size: 14,
                 "aria-label": "sequence name (submitted files are NAME.tum)" }),
    h("select", { class: "suite-seq-run", "aria-label": "ground-truth run" },
      runs.map((r) => h("option", { value: r.id },
        `run #${r.id} · ${r.quality?.verdict || "no verdict"}`))),
    h("label", { class: "inline" }, h("input", { type: "checkbox", class: "suite-seq-hidden" }),
      " hidden ground truth"));
}

function createForm(runs) {
  const rows = h("div", { id: "suite-sequences" }, sequenceRow(runs, 0));
  const add = h("button", { type: "button", class: "secondary", id: "suite-add-sequence",
    onclick: () => rows.append(sequenceRow(runs, rows.children.length)) }, "Add a sequence");
  const field = (id, label, attrs = {}) => [h("label", { for: id }, label),
    h("input", { id, ...attrs })];
  const form = h("form", { class: "card", id: "suite-create", style: "max-width:760px" },
    h("h2", {}, "New benchmark"),
    field("suite-name", "Name", { size: 30, placeholder: "e.g. hall-2026" }),
    field("suite-description", "Description", { size: 70 }),
    h("div", { class: "row" },
      h("div", {}, field("suite-scale", "Score scale (m): 100 · exp(−ATE / scale)",
        { type: "number", step: "any", value: "0.1" })),
      h("div", {}, field("suite-coverage", "Coverage rule: 0 points below",
        { type: "number", step: "any", value: "0.99" })),
      h("div", {}, field("suite-quota", "Submissions per user per day",
        { type: "number", value: "5" }))),
    h("label", {}, "Sequences: a name and the run whose trajectory is its ground truth"),
    rows, h("p", {}, add, " ", h("button", { type: "submit", id: "suite-submit",
                                               disabled: !runs.length }, "Create benchmark")),
    runs.length ? null : h("p", { class: "error" }, "You need a succeeded run first."));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const value = (id) => form.querySelector(`#${id}`).value;
    const sequences = [...rows.querySelectorAll(".suite-seq")].map((row) => ({
      name: row.querySelector(".suite-seq-name").value.trim(),
      run_id: Number(row.querySelector(".suite-seq-run").value),
      hidden: row.querySelector(".suite-seq-hidden").checked }));
    try {
      const suite = await api.post("/suites", {
        name: value("suite-name").trim(), description: value("suite-description"),
        formula: { scale_m: Number(value("suite-scale")),
                   min_coverage: Number(value("suite-coverage")) },
        quota_per_day: value("suite-quota") ? Number(value("suite-quota")) : null, sequences });
      location.hash = `#/benchmark/${suite.id}`;
    } catch (error) { showError(error); }
  });
  return form;
}

export async function render(main) {
  const [suites, runs] = await Promise.all([api.get("/suites"),
    api.get("/runs?state=succeeded&limit=1000")]);
  main.append(h("h1", {}, "Benchmarks"), h("div", { class: "card", id: "suites" },
    suites.length ? table(["benchmark", "version", "quota per day", "created"],
      suites.map((s) => [h("a", { href: `#/benchmark/${s.id}` }, s.name), `v${s.version}`,
        s.quota_per_day ?? "none", timeEl(s.created_at)]),
      { href: (i) => `#/benchmark/${suites[i].id}`, label: "benchmarks" })
      : emptyState("No benchmarks yet: make one below from your ground-truth runs.")),
  createForm(runs));
}
