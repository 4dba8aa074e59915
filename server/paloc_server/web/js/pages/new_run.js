// Queue a run: sequence, prior map, engine preset and an optional initial pose.
import { api } from "../api.js";
import { h, showError } from "../ui.js";

const PRESETS = ["", "os1-128", "os1-64", "vlp16", "hesai", "livox"]; // paloc.presets

function options(items, selected) {
  return items.map((r) => h("option", { value: r.id, selected: String(r.id) === selected },
    `#${r.id} ${r.name}`));
}

export function parsePose(text) {
  const values = text.trim() ? text.trim().split(/[\s,]+/).map(Number) : null;
  if (values && (values.some(Number.isNaN) || ![7, 16].includes(values.length))) {
    throw new Error("initial pose: give 7 numbers (x y z qx qy qz qw) or 16 (a row-major 4x4)");
  }
  return values;
}

function parseOverrides(text) {
  if (!text.trim()) return {};
  try { return JSON.parse(text); } catch (error) {
    throw new Error(`engine overrides: not valid JSON (${error.message})`);
  }
}

export async function render(main, { query }) {
  const [sequences, maps] = await Promise.all([api.get("/sequences"), api.get("/maps")]);
  const sequence = h("select", { id: "run-sequence" }, options(sequences, query.get("sequence")));
  const map = h("select", { id: "run-map" }, options(maps, query.get("map")));
  const preset = h("select", { id: "run-preset" },
    PRESETS.map((p) => h("option", { value: p }, p || "(engine defaults)")));
  const pose = h("input", { id: "run-pose", size: 60,
                            placeholder: "optional: x y z qx qy qz qw (map frame)" });
  const overrides = h("textarea", { id: "run-overrides", rows: 3, cols: 70,
    placeholder: '{"input": {"stop": 60.0, "T_imu_lidar": [...]}}' });
  const submit = h("button", { type: "submit", id: "run-submit",
                               disabled: !sequences.length || !maps.length }, "Start run");
  const form = h("form", { class: "card", style: "max-width:640px" },
    h("h1", {}, "New run"),
    !sequences.length || !maps.length ? h("p", { class: "error" },
      "Upload a sequence and a map first (", h("a", { href: "#/data" }, "Sequences & maps"), ")")
      : null,
    h("label", { for: "run-sequence" }, "Sequence"), sequence,
    h("label", { for: "run-map" }, "Prior map"), map,
    h("label", { for: "run-preset" }, "LiDAR preset"), preset,
    h("label", { for: "run-pose" }, "Initial pose (leave empty for automatic initialisation)"),
    pose,
    h("label", { for: "run-overrides" }, "Engine overrides (JSON, optional; see docs/engine.md)"),
    overrides, h("p", {}, submit));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    submit.disabled = true;
    try {
      const run = await api.post("/runs", {
        sequence_id: Number(sequence.value), map_id: Number(map.value), preset: preset.value,
        initial_pose: parsePose(pose.value), overrides: parseOverrides(overrides.value),
      });
      location.hash = `#/run/${run.id}`;
    } catch (error) {
      showError(error);
      submit.disabled = false;
    }
  });
  main.append(form);
}
