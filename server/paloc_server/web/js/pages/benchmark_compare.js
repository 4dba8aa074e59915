// Two submissions to one benchmark, sequence by sequence: each one's figures and the change
// from the first to the second (hidden sequences show the same aggregate figures as always).
import { api } from "../api.js";
import { fmt, h, numCell, table } from "../ui.js";

const signed = (v, format) => (v === null || v === undefined ? "–"
  : `${v > 0 ? "+" : ""}${format(v)}`);

export async function render(main, { id, query }) {
  const version = query.get("version");
  const comparison = await api.get(`/suites/${id}/compare?a=${query.get("a")}`
    + `&b=${query.get("b")}${version ? `&version=${version}` : ""}`);
  const { a, b } = comparison;
  const name = (s) => `#${s.id} ${s.label || ""} (${s.username})`;
  main.append(h("h1", {}, "Compare submissions"),
    h("p", {}, h("a", { href: `#/benchmark/${id}?version=${comparison.version}` },
      "Back to the benchmark"), ` · version ${comparison.version}`),
    h("div", { class: "card", id: "submission-compare" },
      table(["sequence", `ATE ${name(a)}`, `ATE ${name(b)}`, "ATE change", "score A", "score B",
             "score change", "coverage A", "coverage B"],
        [...comparison.sequences.map((row) => [
          row.hidden ? `${row.sequence} (hidden)` : row.sequence,
          numCell(fmt.cm(row.a.ate_rmse)), numCell(fmt.cm(row.b.ate_rmse)),
          numCell(signed(row.difference.ate_rmse, fmt.cm)),
          numCell(fmt.num(row.a.score, 2)), numCell(fmt.num(row.b.score, 2)),
          numCell(signed(row.difference.score, (v) => fmt.num(v, 2))),
          numCell(fmt.pct(row.a.coverage)), numCell(fmt.pct(row.b.coverage))]),
        [h("strong", {}, "overall"), numCell(fmt.cm(a.ate_rmse)), numCell(fmt.cm(b.ate_rmse)),
          numCell(signed(b.ate_rmse - a.ate_rmse, fmt.cm)), numCell(fmt.num(a.score, 2)),
          numCell(fmt.num(b.score, 2)), numCell(signed(b.score - a.score, (v) => fmt.num(v, 2))),
          numCell(fmt.pct(a.coverage)), numCell(fmt.pct(b.coverage))]],
        { label: "sequence by sequence" })));
}
