"""The scene of a running run: the prior map, a grid, the trajectory so far, and a script that
keeps polling the run and grows the trajectory in the open viewer.

viser's client plays a ``.viser`` recording once; it has no way to fetch more of a scene. So
the live scene is a small static recording (map, grid, legend, the frames tracked when it was
built) carrying a ``RunJavascriptMessage``: the script fetches the run's live document (the
engine's ``live.json``, ``paloc.engine.live``) about once a second and hands the client the
same scene messages a viser server would send, through the hook the client exposes for its
own end-to-end tests (``window.__viserMutable``: its message queue and render request). It
replaces the ``/live/trajectory`` line (coloured by what the tracking knew of each frame),
moves the ``/live/current`` frame, optionally moves the camera with it ("follow"), and, once
the run has finished, opens the final recorded scene. A client without the hook shows the
scene as built, and the panel says to reload for more.
"""

from __future__ import annotations

import json

import numpy as np

from paloc.io.local_origin import local_origin
from paloc.viewer import palette
from paloc.viewer.axes import BODY_AXES_PX, add_axes
from paloc.viewer.grid import add_grid
from paloc.viewer.legend import Entry, Legend, send
from paloc.viewer.lod import lod_downsample
from paloc.viewer.offline_server import offline_server
from paloc.viewer.scene_geometry import camera_view, map_point_size, polyline, scene_unit
from paloc.viewer.scene_legend import grid_words, height_entry
from paloc.viewer.scene_options import SceneOptions

PANEL_ID = "paloc-live"
POLL_MS = 1000
LINE_PX = 7.0
STATE_COLOURS = {  # live state -> the certification colour it will most likely become
    "registered": palette.STATUS["certified"],
    "bridging": palette.STATUS["bridged"],
    "lost": palette.STATUS["lost"],
}
STATE_LABELS = {
    "registered": "registered to the map",
    "bridging": "bridged (odometry and IMU)",
    "lost": "lost",
}


def live_positions(document: dict | None) -> np.ndarray:
    if not document or not document.get("frames"):
        return np.zeros((0, 3))
    return np.asarray(document["xyz"], dtype=np.float64).reshape(-1, 3)


def live_segments(
    document: dict, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # (n-1, 2, 3) float32 segments, (n-1, 2, 3) uint8 colours
    """The trajectory line as the script draws it: segment i ends at frame i + 1 and takes
    that frame's colour (``scene_geometry.segment_colors``)."""
    xyz = live_positions(document) - origin
    colours = np.array(
        [palette.for_lines(STATE_COLOURS.get(s, palette.NO_STATUS)) for s in document["state"]],
        np.uint8,
    ).reshape(-1, 3)
    return polyline(xyz).astype(np.float32), np.repeat(colours[1:, None], 2, axis=1)


VIEW_M = 20.0  # a trajectory shorter than this is shown with the map this far around it


def view_extent(positions: np.ndarray, prior_points: np.ndarray | None) -> np.ndarray:
    """What the starting camera frames: the trajectory so far once it spans ``VIEW_M``;
    before that, with the map around its last pose (or around the map's middle before the
    first frame), so that a run opened early shows where it is, not a whole campus or a
    close-up of two poses."""
    if len(positions) and np.ptp(positions[:, :2], axis=0).max() >= VIEW_M:
        return positions
    if prior_points is None:
        return positions if len(positions) else np.zeros((1, 3))
    centre = positions[-1] if len(positions) else np.median(prior_points, axis=0)
    near = prior_points[np.abs(prior_points[:, :2] - centre[:2]).max(axis=1) <= VIEW_M]
    return np.vstack([positions.reshape(-1, 3), near, centre[None]])


def live_legend(title: str, height: tuple[float, float] | None, grid_cell: float | None) -> Legend:
    legend = Legend(title)
    legend.section(
        "trajectory so far: tracking state",
        [
            Entry(s, STATE_LABELS[s], palette.to_hex(rgb), shape="line")
            for s, rgb in STATE_COLOURS.items()
        ],
    )
    other = [Entry("current-frame", "current frame (axes)", "#ececec")]
    if height is not None:
        other.append(height_entry(*height))
    legend.section("scene", other)
    legend.note = (
        "live: the filter's poses as tracked; the smoothed trajectory and its certification "
        f"come when the run ends; grid: {grid_words(grid_cell)}"
    )
    return legend


def live_recording(
    prior_points: np.ndarray | None,
    document: dict | None,
    poll_url: str,
    title: str = "Live run",
    ceiling: float | None = None,
) -> bytes:
    """The ``.viser`` bytes of the live scene; ``poll_url`` answers the script's polls
    (``{"state", "stage", "live": <live document or null>, "viewer_url"}``)."""
    positions = live_positions(document)
    if prior_points is not None and len(positions) and ceiling is not None:
        prior_points = prior_points[prior_points[:, 2] <= positions[:, 2].max() + ceiling]
    if prior_points is not None and not len(prior_points):
        prior_points = None
    extent = positions if len(positions) else prior_points
    if extent is None:
        extent = np.zeros((1, 3))
    origin = local_origin(extent)
    unit = scene_unit(extent - origin)
    with offline_server() as server:
        scene = server.scene
        height = None
        ground = float(extent[:, 2].min()) - 1.0
        look_at, eye = camera_view(view_extent(positions, prior_points) - origin)
        if prior_points is not None:
            anchors = (
                positions if len(positions) else prior_points[:: max(1, len(prior_points) // 50)]
            )
            span = float(np.linalg.norm(np.ptp(extent[:, :2], axis=0)))
            pts, lod = lod_downsample(
                prior_points, anchors, SceneOptions.max_map_points, max(8.0, 0.3 * span)
            )
            height = palette.height_range(pts[:, 2])
            ground = float(np.percentile(pts[:, 2], 1)) - origin[2]
            scene.add_point_cloud(
                "/prior_map",
                (pts - origin).astype(np.float32),
                palette.height_colors(pts[:, 2], *height),
                point_size=map_point_size(lod.voxel, pts, float(np.linalg.norm(eye - look_at))),
                precision="float32",
                point_shading="flat",
            )
        lo, hi = (extent - origin)[:, :2].min(axis=0), (extent - origin)[:, :2].max(axis=0)
        _, cell = add_grid(
            scene, (lo + hi) / 2, 10.0 * np.ceil((hi - lo + 10.0) / 10.0), ground - 0.01
        )
        server.initial_camera.look_at = tuple(float(v) for v in look_at)
        server.initial_camera.position = tuple(float(v) for v in eye)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        if document is not None and len(positions) >= 2:
            segments, seg_colours = live_segments(document, origin)
            scene.add_line_segments(
                "/live/trajectory",
                segments,
                seg_colours,
                thickness=LINE_PX,
                thickness_units="screen",
            )
        last = positions[-1] - origin if len(positions) else look_at
        wxyz = tuple(document["wxyz"][-1]) if len(positions) else (1.0, 0.0, 0.0, 0.0)
        add_axes(scene, "/live/current", 4.0 * unit, BODY_AXES_PX, last, wxyz)
        send(server, live_legend(title, height, cell))
        _send_script(server, live_script(poll_url, origin, document, title))
        return server.get_scene_serializer().serialize()


def _send_script(server, source: str) -> None:
    from viser import _messages

    server._websock_server.queue_message(_messages.RunJavascriptMessage(source=source))


def live_script(
    poll_url: str, origin: np.ndarray, document: dict | None, title: str = "Live run"
) -> str:
    config = {
        "url": poll_url,
        "origin": [float(v) for v in origin],
        "colors": {s: [int(v) for v in palette.for_lines(rgb)] for s, rgb in STATE_COLOURS.items()},
        "fallback": [int(v) for v in palette.for_lines(palette.NO_STATUS)],
        "px": LINE_PX,
        "poll_ms": POLL_MS,
        "id": PANEL_ID,
        "pass": (document or {}).get("pass", 0),
        "frames": (document or {}).get("frames", 0),
        "title": title,
    }
    return _SCRIPT.replace("__CONFIG__", json.dumps(config))


_SCRIPT = r"""(() => {
  if (window.__palocLive) return; // the client runs recorded messages again on a loop
  const cfg = __CONFIG__;
  document.title = `${cfg.title} · PALoc-GT`;
  const live = (window.__palocLive = {
    frames: cfg.frames, pass: cfg.pass, polls: 0, state: "", follow: false, drawn: cfg.frames,
  });
  const css = `#${cfg.id}{position:fixed;left:12px;bottom:64px;z-index:1000;max-width:340px;
    background:rgba(20,23,30,.86);color:#e8ebf0;font:12px/1.45 system-ui,sans-serif;
    padding:8px 12px;border-radius:8px;box-shadow:0 2px 10px rgba(0,0,0,.35)}
    #${cfg.id} .pl-title{font-weight:700;font-size:13px} #${cfg.id} label{display:block;
    margin-top:4px;cursor:pointer}`;
  const style = document.createElement("style");
  style.textContent = css;
  document.head.appendChild(style);
  const panel = document.createElement("div");
  panel.id = cfg.id;
  panel.innerHTML = '<div class="pl-title">Live run</div><div class="pl-status" role="status"'
    + ' aria-live="polite">waiting for the run…</div><label><input type="checkbox"'
    + ' class="pl-follow"> follow the current frame</label>';
  document.body.appendChild(panel);
  const status = panel.querySelector(".pl-status");
  const follow = panel.querySelector(".pl-follow");
  follow.addEventListener("change", () => { live.follow = follow.checked; moveCamera(); });
  const say = (text) => { status.textContent = text; };
  const viewer = () => window.__viserMutable || null;

  function send(messages) {
    const m = viewer();
    if (!m) return false;
    for (const message of messages) m.messageQueue.push(message);
    m.requestRender();
    return true;
  }

  function moveCamera() {
    const m = viewer();
    const node = m && m.nodeRefFromName["/live/current"];
    if (!live.follow || !node || !m.cameraControl) return;
    const p = node.getWorldPosition(node.position.clone());
    m.cameraControl.moveTo(p.x, p.y, p.z, true);
    m.requestRender();
  }

  function draw(doc) {
    const n = doc.frames, o = cfg.origin, xyz = doc.xyz;
    const messages = [];
    if (n >= 2) {
      const points = new Float32Array((n - 1) * 6), colors = new Uint8Array((n - 1) * 6);
      for (let i = 1; i < n; i++) {
        const c = cfg.colors[doc.state[i]] || cfg.fallback;
        for (let j = 0; j < 3; j++) {
          points[(i - 1) * 6 + j] = xyz[i - 1][j] - o[j];
          points[(i - 1) * 6 + 3 + j] = xyz[i][j] - o[j];
          colors[(i - 1) * 6 + j] = c[j];
          colors[(i - 1) * 6 + 3 + j] = c[j];
        }
      }
      messages.push({ type: "LineSegmentsMessage", name: "/live/trajectory", owner: "",
        virtual: false, props: { points, colors, thickness: cfg.px, scale: 1,
          thickness_units: "screen" } });
    }
    if (n >= 1) {
      const p = xyz[n - 1];
      messages.push({ type: "SetPositionMessage", name: "/live/current", owner: "",
        position: [p[0] - o[0], p[1] - o[1], p[2] - o[2]] });
      messages.push({ type: "SetOrientationMessage", name: "/live/current", owner: "",
        wxyz: doc.wxyz[n - 1] });
    }
    if (send(messages)) {
      live.drawn = n;
      setTimeout(moveCamera, 200);
    }
  }

  // the frames received so far; a document from frame ``from`` on replaces the ones after it
  const have = { t: [], xyz: [], wxyz: [], state: [] };
  function merged(doc) {
    const from = doc.from || 0;
    for (const key of Object.keys(have)) {
      have[key] = have[key].slice(0, from).concat(doc[key] || []);
    }
    return { ...doc, ...have, frames: have.xyz.length };
  }

  async function poll() {
    let answer;
    try {
      // only the frames this scene lacks (a 30-min run's whole document is ~0.7 MB)
      const tail = `after=${have.xyz.length}&pass=${live.pass || 0}`;
      const response = await fetch(cfg.url + (cfg.url.includes("?") ? "&" : "?") + tail,
                                   { cache: "no-store" });
      if (response.status === 403 || response.status === 404) {
        const detail = (await response.json().catch(() => ({}))).detail;
        say(detail || `the live link stopped working (${response.status})`);
        live.state = "stopped";
        return;
      }
      if (!response.ok) throw new Error(`HTTP ${response.status}`);
      answer = await response.json();
    } catch (error) {
      say(`cannot reach the service (${error.message}); retrying…`);
      setTimeout(poll, 3 * cfg.poll_ms);
      return;
    }
    live.polls += 1;
    live.state = answer.state;
    const doc = answer.live && merged(answer.live);
    if (doc && (doc.frames !== live.drawn || doc.pass !== live.pass || doc.stage !== live.stage)) {
      live.pass = doc.pass;
      live.stage = doc.stage;
      live.frames = doc.frames;
      draw(doc);
    }
    panel.dataset.frames = String(live.drawn);
    panel.dataset.state = answer.state;
    const total = (doc && doc.frames_total) || answer.frames_total;
    const count = `${live.drawn} frame${live.drawn === 1 ? "" : "s"}`
      + (total ? ` of ${total}` : "");
    if (answer.state === "succeeded") {
      if (answer.viewer_url) {
        say(`finished (${count}): opening the final scene…`);
        setTimeout(() => location.replace(answer.viewer_url), 800);
      } else {
        say(`finished (${count}); no 3D scene was recorded`);
      }
      return;
    }
    if (answer.state === "failed" || answer.state === "cancelled") {
      say(`the run ${answer.state}` + (answer.error ? `: ${answer.error}` : "")
          + ` (${count} shown)`);
      return;
    }
    if (!viewer()) {
      say(`${count} tracked; this viewer cannot be updated in place: reload the page`);
    } else if (answer.state === "queued") {
      say("queued: waiting for a worker…");
    } else if (!doc && live.drawn) { // tracking is over: the engine writes, the worker records
      say(`tracked ${count}; ` + (answer.stage === "recording" ? "recording the final scene…"
        : "writing the results…"));
    } else if (!doc) {
      say(`${answer.stage || "starting"}: waiting for the first tracked frames…`);
    } else {
      say(`${doc.stage === "smoothing" ? "smoothing" : "tracking"}: ${count}`);
    }
    setTimeout(poll, cfg.poll_ms);
  }
  poll();
})();"""
