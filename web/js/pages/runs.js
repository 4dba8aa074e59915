// All visible runs with live state and progress (polled: the API has no event stream).
import { api } from "../api.js";
import { clearBanner, fmt, h, runProgress, showError, stateBadge, table } from "../ui.js";

export const POLL_MS = 1500;

// Call fn now and every ms until stopped; a failure is shown and cleared once it works again.
export function poll(fn, ms = POLL_MS) {
  let timer = null, stopped = false, failing = false;
  const tick = async () => {
    try {
      await fn();
      if (failing) clearBanner();
      failing = false;
    } catch (error) { showError(error); failing = true; }
    if (!stopped) timer = setTimeout(tick, ms);
  };
  const first = tick();
  const stop = () => { stopped = true; clearTimeout(timer); };
  return { first, stop };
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

  async function refresh() {
    const [runs, sequences, maps] = await Promise.all([api.get("/runs?limit=200"),
      api.get("/sequences"), api.get("/maps")]);
    const names = (items) => Object.fromEntries(items.map((r) => [r.id, r.name]));
    const seq = names(sequences), map = names(maps);
    const check = (id) => {
      const el = h("input", { type: "checkbox", "data-run": id, checked: selected.has(id) });
      el.addEventListener("change", () => (el.checked ? selected.add(id) : selected.delete(id)));
      return el;
    };
    box.replaceChildren(runs.length ? table(
      ["", "run", "sequence", "map", "preset", "state", "progress", "created", "error"],
      runs.map((r) => [check(r.id), h("a", { href: `#/run/${r.id}` }, `#${r.id}`),
        h("a", { href: `#/compare?sequence=${r.sequence_id}`, title: "compare runs of it" },
          seq[r.sequence_id] || `#${r.sequence_id}`), map[r.map_id] || `#${r.map_id}`,
        r.preset || "default", stateBadge(r.state), runProgress(r),
        fmt.time(r.created_at), h("span", { class: "error" }, r.error || "")]))
      : h("p", { class: "muted" }, "No runs yet."));
    box.querySelectorAll("tbody tr").forEach((tr, i) => {
      tr.dataset.run = runs[i].id;
      tr.dataset.state = runs[i].state;
      tr.dataset.stage = runs[i].progress?.stage || "";
    });
  }
  const { first, stop } = poll(refresh);
  await first;
  return stop;
}
