// Sequences and maps: drag-and-drop (or pick) files, one resumable tus upload and progress bar
// per file, then the reader's metadata once the server validated it.
import { api } from "../api.js";
import { EXTENSIONS, kindOf, upload } from "../tus.js";
import { emptyState, fmt, h, showError, table, timeEl } from "../ui.js";

function uploadRow(file) {
  const bar = h("div", { style: "width:0%" });
  const status = h("small", { class: "muted" }, "waiting");
  const row = h("div", { class: "upload", "data-file": file.name },
    h("strong", {}, file.name), h("div", { class: "bar" }, bar), status,
    h("small", { class: "muted" }, fmt.bytes(file.size)));
  return {
    row,
    report({ sent, total, status: text, lost, resumed }) {
      if (resumed) row.dataset.resumedAt = String(sent);
      bar.style.width = `${((100 * sent) / Math.max(total, 1)).toFixed(1)}%`;
      status.textContent = `${text} · ${fmt.bytes(sent)}`;
      status.className = lost ? "error" : "muted";
    },
    done(text, ok) {
      row.querySelector(".bar").className = ok ? "bar done" : "bar bad";
      if (ok) bar.style.width = "100%";
      status.textContent = text;
      status.className = ok ? "" : "error";
      row.dataset.state = ok ? "complete" : "failed";
    },
  };
}

const sequenceInfo = (info) => [info.format, fmt.secs(info.duration), `${info.scan_count} scans`,
  info.lidar_topic, `${info.imu_count} IMU`].filter(Boolean).join(" · ");
const mapInfo = (info) => [info.format, `${info.count} points`,
  info.extent_min && info.extent_max ? `extent ${info.extent_max.map((v, i) =>
    (v - info.extent_min[i]).toFixed(1)).join(" × ")} m` : null].filter(Boolean).join(" · ");

async function listing(box) {
  const [sequences, maps] = await Promise.all([api.get("/sequences"), api.get("/maps")]);
  const rows = (items, describe, kind) => items.map((r) => [r.id, r.name, describe(r.info || {}),
    fmt.bytes(r.size), timeEl(r.created_at),
    kind === "sequence" ? h("a", { href: `#/new?sequence=${r.id}` }, "new run") : ""]);
  box.replaceChildren(
    h("h2", {}, "Sequences"),
    sequences.length ? table(["id", "name", "metadata", "size", "uploaded", ""],
                             rows(sequences, sequenceInfo, "sequence"))
      : emptyState("No sequences yet: drop a bag above."),
    h("h2", {}, "Maps"),
    maps.length ? table(["id", "name", "metadata", "size", "uploaded", ""],
                        rows(maps, mapInfo, "map"))
      : emptyState("No prior maps yet: drop a map above."));
  box.querySelectorAll("table").forEach((t, i) => { t.id = i ? "maps" : "sequences"; });
}

export async function render(main) {
  const rows = h("div", { id: "uploads" });
  const picker = h("input", { type: "file", multiple: true, id: "file-input",
    accept: [...EXTENSIONS.sequence, ...EXTENSIONS.map].join(",") });
  const drop = h("div", { class: "drop", id: "drop" },
    h("p", {}, "Drop bags (", EXTENSIONS.sequence.join(" "), ") and prior maps (",
      EXTENSIONS.map.join(" "), ") here"), h("p", {}, "or ", picker));
  const box = h("div", { class: "card", id: "listing" });
  main.append(h("h1", {}, "Sequences and maps"), h("div", { class: "card" }, drop, rows), box);

  async function start(files) {
    for (const file of files) {
      const ui = uploadRow(file);
      rows.append(ui.row);
      upload(file, { kind: kindOf(file.name), report: ui.report })
        .then((info) => {
          ui.done(info.duplicate ? "already uploaded (same sha256)" : "validated", true);
          return listing(box);
        })
        .catch((error) => { ui.done(error.message, false); showError(error); });
    }
  }
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    start([...e.dataTransfer.files]);
  });
  picker.addEventListener("change", () => { start([...picker.files]); picker.value = ""; });
  try { await listing(box); } catch (error) { showError(error); }
}
