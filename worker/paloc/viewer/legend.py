"""The legend: what each colour of the scene means, drawn over the 3D view.

viser records no GUI in a ``.viser`` file, so the legend is a small HTML panel that a
``RunJavascriptMessage`` (which recordings keep and the client runs) puts into the page; the
live server sends the same message, and again when the trajectory's colouring changes. The
script also paints the page's background dark. The panel is rebuilt, never appended (the
client replays the message when a playback loops), and every entry carries ``data-*``
attributes so a test can read it back from the DOM.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field

from paloc.viewer import palette

PANEL_ID = "paloc-legend"


@dataclass
class Entry:
    key: str  # stable name for tests, e.g. "certified" or "map-height"
    label: str
    color: str = ""  # CSS colour of a swatch or a line
    gradient: str = ""  # CSS gradient of a colour bar
    low: str = ""  # colour bar ends, with units
    high: str = ""
    shape: str = "swatch"  # swatch | line | bar


@dataclass
class Legend:
    title: str
    sections: list[tuple[str, list[Entry]]] = field(default_factory=list)
    note: str = ""

    def section(self, heading: str, entries: list[Entry]) -> None:
        if entries:
            self.sections.append((heading, entries))

    def html(self) -> str:
        out = [f'<div class="pl-title">{html.escape(self.title)}</div>']
        for heading, entries in self.sections:
            out.append(f'<div class="pl-head">{html.escape(heading)}</div>')
            for e in entries:
                attrs = f'data-key="{html.escape(e.key)}" data-color="{html.escape(e.color)}"'
                label = html.escape(e.label)
                if e.shape == "bar":
                    out.append(
                        f'<div class="pl-row" {attrs}><span class="pl-bar" style="background:'
                        f'{e.gradient}"></span><span>{label}</span><span class="pl-ends">'
                        f"{html.escape(e.low)} – {html.escape(e.high)}</span></div>"
                    )
                else:
                    out.append(
                        f'<div class="pl-row" {attrs}><span class="pl-{e.shape}" '
                        f'style="background:{e.color}"></span><span>{label}</span></div>'
                    )
        if self.note:
            out.append(f'<div class="pl-note">{html.escape(self.note)}</div>')
        return "".join(out)

    def markdown(self) -> str:
        """The same content for the live GUI panel (colours named by their hex code)."""
        lines = [f"**{self.title}**"]
        for heading, entries in self.sections:
            lines.append(f"*{heading}*")
            for e in entries:
                if e.shape == "bar":
                    lines.append(f"- {e.label}: {e.low} – {e.high}")
                else:
                    lines.append(f"- {e.label} `{e.color}`")
        return "  \n".join(lines)

    def script(self) -> str:
        """JavaScript that (re)builds the panel in the viewer page."""
        import hashlib

        body = self.html()
        version = hashlib.sha1(body.encode()).hexdigest()[:12]
        fills = {
            "__BG__": palette.to_hex(palette.BACKGROUND),
            "__V__": version,
            "__ID__": PANEL_ID,
            "__CSS__": json.dumps(_CSS),
            "__HTML__": json.dumps(body),
        }
        script = _SCRIPT
        for key, value in fills.items():
            script = script.replace(key, value)
        return script


_CSS = (
    f"#{PANEL_ID}{{position:fixed;top:12px;left:12px;z-index:1000;max-width:300px;"
    "background:rgba(20,23,30,.86);color:#e8ebf0;font:12px/1.45 system-ui,sans-serif;"
    "padding:9px 12px;border-radius:8px;box-shadow:0 2px 10px rgba(0,0,0,.35);"
    "pointer-events:auto}"
    f"#{PANEL_ID} .pl-title{{font-weight:700;font-size:13px;margin-bottom:2px}}"
    f"#{PANEL_ID} .pl-head{{color:#9aa4b5;margin-top:6px;text-transform:uppercase;"
    "font-size:10px;letter-spacing:.06em}"
    f"#{PANEL_ID} .pl-row{{display:flex;align-items:center;gap:7px}}"
    f"#{PANEL_ID} .pl-swatch{{width:12px;height:12px;border-radius:3px;flex:none}}"
    f"#{PANEL_ID} .pl-line{{width:18px;height:4px;border-radius:2px;flex:none}}"
    f"#{PANEL_ID} .pl-bar{{width:70px;height:9px;border-radius:2px;flex:none}}"
    f"#{PANEL_ID} .pl-ends{{color:#9aa4b5;margin-left:auto;white-space:nowrap}}"
    f"#{PANEL_ID} .pl-note{{color:#9aa4b5;margin-top:6px}}"
    # viser's notices (e.g. "software WebGL") sit top left, under the legend: bottom right,
    # above the playback bar, instead
    ".mantine-Notifications-root{top:auto!important;left:auto!important;right:1em!important;"
    "bottom:4.5em!important}"
)

_SCRIPT = """(() => {
  // the client runs this again whenever a playback loops: do nothing when it is in place
  const current = document.getElementById("__ID__");
  if (current && current.dataset.v === "__V__") return;
  // the dark background, as CSS on the page behind the transparent WebGL canvas (a
  // background image would halve the frame rate of software WebGL; a background on the
  // canvas itself hides the scene)
  document.body.style.background = "__BG__";
  // the tab names the page and carries the web UI's icon, not the viewer library's
  if (!document.title.endsWith("PALoc-GT")) document.title = "3D viewer · PALoc-GT";
  if (location.pathname.startsWith("/viewer/")) { // served by the web service
    document.querySelectorAll("link[rel=icon]").forEach((l) => { l.href = "/favicon.svg"; });
  }
  document.querySelectorAll("canvas").forEach((c) => {
    for (let e = c.parentElement; e && e !== document.body; e = e.parentElement) {
      if (getComputedStyle(e).backgroundColor === "rgb(255, 255, 255)") {
        e.style.background = "__BG__";
      }
    }
  });
  let style = document.getElementById("__ID__-style");
  if (!style) {
    style = document.createElement("style");
    style.id = "__ID__-style";
    document.head.appendChild(style);
  }
  style.textContent = __CSS__;
  let panel = document.getElementById("__ID__");
  if (!panel) {
    panel = document.createElement("div");
    panel.id = "__ID__";
    panel.setAttribute("role", "note");
    panel.setAttribute("aria-label", "legend");
    document.body.appendChild(panel);
  }
  panel.innerHTML = __HTML__;
  panel.dataset.v = "__V__";
})();"""


def send(server, legend: Legend) -> None:
    """Queue the legend's script on ``server`` (recorded in a ``.viser`` file as well)."""
    from viser import _messages

    server._websock_server.queue_message(_messages.RunJavascriptMessage(source=legend.script()))
