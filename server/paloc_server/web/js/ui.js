// Small DOM helpers shared by the pages: element builder, banner messages, number formats.

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on")) el.addEventListener(key.slice(2), value);
    else if (key === "class") el.className = value;
    else el.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

const banner = () => document.getElementById("banner");

export function showError(error) {
  const el = banner();
  el.className = "";
  el.textContent = error instanceof Error ? error.message : String(error);
  el.hidden = false;
}

export function showInfo(text) {
  const el = banner();
  el.className = "info";
  el.textContent = text;
  el.hidden = false;
}

export function clearBanner() { banner().hidden = true; }

export function setTitle(text) { document.title = text ? `${text} · PALoc-GT` : "PALoc-GT"; }

// The API's times are UTC, sometimes without the "Z".
const utcDate = (iso) => new Date(/[zZ]|[+-]\d\d:?\d\d$/.test(iso) ? iso : `${iso}Z`);

// A time in the user's locale; hovering shows it in UTC.
export function timeEl(iso) {
  if (!iso) return "–";
  const d = utcDate(iso);
  return h("time", { datetime: d.toISOString(),
                     title: `${d.toISOString().replace("T", " ").slice(0, 19)} UTC` },
    d.toLocaleString());
}

export const fmt = {
  num: (v, digits = 3) => (v === null || v === undefined || Number.isNaN(v) ? "–"
    : Number(v).toFixed(digits)),
  cm: (v) => (v === null || v === undefined ? "–" : `${(v * 100).toFixed(2)} cm`),
  pct: (v, digits = 1) => (v === null || v === undefined ? "–" : `${(v * 100).toFixed(digits)} %`),
  bytes: (n) => {
    const units = ["B", "KB", "MB", "GB", "TB"];
    let i = 0;
    while (n >= 1024 && i < units.length - 1) { n /= 1024; i++; }
    return `${n.toFixed(i ? 1 : 0)} ${units[i]}`;
  },
  time: (iso) => (iso ? utcDate(iso).toLocaleString() : "–"),
  secs: (s) => (s === null || s === undefined ? "–" : s < 90 ? `${s.toFixed(0)} s`
    : `${(s / 60).toFixed(1)} min`),
};

// A run's job state. "succeeded" is green only when the quality verdict is pass: a run whose
// ground truth is degraded, failed or unrated has finished computing, nothing more.
export function stateBadge(run) {
  const certified = run.state !== "succeeded" || run.quality?.verdict === "pass";
  return h("span", { class: `state ${run.state}${certified ? "" : " uncertified"}` }, run.state);
}

// The quality verdict of a succeeded run: pass / degraded / fail (partial when the engine
// ended early), "no verdict" when the engine wrote none; nothing for other states.
export function verdictOf(run) {
  if (run.state !== "succeeded") return null;
  return run.quality?.verdict || "unrated";
}

export function verdictBadge(run, { big = false } = {}) {
  const verdict = verdictOf(run);
  if (!verdict) return null;
  const partial = run.engine_status === "partial";
  const text = verdict === "unrated" ? "no verdict" : partial ? `${verdict} · partial` : verdict;
  return h("span", { class: `verdict ${verdict}${big ? " big" : ""}`, "data-verdict": verdict,
                     title: (run.quality?.reasons || []).join("; ") || null }, text);
}

// Progress bar and text for a run's progress dict; a finished bar takes the verdict's colour.
export function runProgress(run) {
  const p = run.progress || {};
  const frac = run.state === "succeeded" ? 1
    : p.frames_total ? p.frames_done / p.frames_total : 0;
  const done = { pass: "bar done", degraded: "bar warn", fail: "bar bad" };
  const cls = run.state === "succeeded" ? done[verdictOf(run)] || "bar unrated"
    : ["failed", "cancelled"].includes(run.state) ? "bar bad" : "bar";
  const text = [p.stage, p.frames_total ? `${p.frames_done}/${p.frames_total}` : null,
                p.eta_s ? `ETA ${fmt.secs(p.eta_s)}` : null].filter(Boolean).join(" · ");
  return h("div", { class: "progress" },
    h("div", { class: cls }, h("div", { style: `width:${(frac * 100).toFixed(1)}%` })),
    h("small", { class: "muted" }, text));
}

// A table; with ``href(i)`` each row is reachable with the keyboard: Tab or the arrow keys
// move between rows, Enter opens the row's page (a click on the row does too).
export function table(headers, rows, { href = null, label = null } = {}) {
  const numeric = (i) => rows.length && rows[0][i] instanceof Node
    && rows[0][i].classList.contains("num");
  const row = (r, i) => {
    const tr = h("tr", {}, r.map((c) =>
      (c instanceof Node && c.tagName === "TD" ? c : h("td", {}, c))));
    const target = href ? href(i) : null;
    if (target) {
      tr.tabIndex = 0;
      tr.classList.add("link");
      tr.dataset.href = target;
      tr.addEventListener("keydown", (event) => {
        const next = { ArrowDown: tr.nextElementSibling, ArrowUp: tr.previousElementSibling };
        if (event.key === "Enter" && event.target === tr) location.hash = target;
        else if (next[event.key]?.tabIndex === 0) { event.preventDefault(); next[event.key].focus(); }
      });
      tr.addEventListener("click", (event) => {
        if (!event.target.closest("a, button, input, select, label")) location.hash = target;
      });
    }
    return tr;
  };
  return h("table", { "aria-label": label }, h("thead", {}, h("tr", {}, headers.map((c, i) =>
    h("th", { scope: "col", class: numeric(i) ? "num" : null }, c)))),
    h("tbody", {}, rows.map(row)));
}

// What a page shows when it has nothing to list: a sentence and where to go next.
export function emptyState(text, ...next) {
  return h("div", { class: "empty", role: "status" }, h("p", {}, text), next.length
    ? h("p", {}, next) : null);
}

export const numCell = (text) => h("td", { class: "num" }, text);
