"""Frame rate of the 3D viewer on a large prior map, in headless Chromium with software WebGL.

A synthetic site (ground, walls, pillars, boxes; ``--points`` points, 2 M by default) and a
loop trajectory through it (with the current-scan overlay, 1000 points) are recorded to a
``.viser`` file with the viewer's level of detail (``--budget`` map points sent), served with
viser's client, and opened at 1400x900 in
Debian's chromium with SwiftShader (the flags of ``paloc.viewer.chromium``). The camera is
orbited with real mouse drags (CDP ``Input.dispatchMouseEvent``, left button held) while the
recording plays, in ``--windows`` windows of ``--seconds``.

What is counted are redraws of the scene, not requestAnimationFrame callbacks: the client
renders on demand, so a page whose camera does not move runs rAF at 40+ fps while drawing
nothing (the earlier version of this benchmark counted those and dispatched synthetic
pointer events that did not move the camera). A script injected before the page loads
counts ``clear`` calls on the canvas's own framebuffer, one per scene render. The chromium
processes' CPU time per redraw is reported too, in all and by process type (the GPU
process is where SwiftShader draws): on a shared machine it varies less than the frame rate,
which is the share of CPU chromium gets divided by it. So are the draw calls and the bytes of
buffer data uploaded per redraw (a scene that re-sent its map every frame would show there)
and the size of the canvas's drawing buffer. The WebGL renderer (``UNMASKED_RENDERER_WEBGL``)
is printed with the figures, and so is ``cpu_reference_ms``, a fixed single-thread workload
timed just before: a virtual machine's speed drifts from minute to minute, and the frame rate
with it.

    python benchmarks/bench_viewer_fps.py                       # 2 M points, default budget
    python benchmarks/bench_viewer_fps.py --budget 25000        # the small scene
    python benchmarks/bench_viewer_fps.py --budget 0            # the whole map
    python benchmarks/bench_viewer_fps.py --empty               # an empty animated scene
    python benchmarks/bench_viewer_fps.py --per-draw            # ms per draw call instead

``--per-draw`` times each draw call of a redraw on its own: a one-pixel ``readPixels``
before and after it makes the GPU process finish it (the time of a ``readPixels`` alone is
taken off). That serialises SwiftShader's work, so the frame rate it leaves is no measure;
what it gives is each draw's share, keyed by primitive and vertex count (a point cloud of
N points is ``points n=N``; viser's background quad is ``triangles n=6``).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import http.server
import json
import os
import re
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.viewer.chromium import Chromium, find_chromium
from paloc.viewer.client import client_dir, playback_url
from paloc.viewer.recording import record_run
from paloc.viewer.run_outputs import Diagnostics, FrameScans, RunOutputs
from paloc.viewer.scene_options import SceneOptions

WIDTH, HEIGHT = 1400, 900


def cpu_reference_ms(repeats: int = 3) -> float:
    """Median ms of a fixed single-thread workload (300 k chained SHA-256 digests): this VM's
    speed of the moment, which varies by +-15 % from minute to minute and moves the frame
    rate with it."""
    import hashlib

    times = []
    for _ in range(repeats):
        t0, digest = time.perf_counter(), b"x"
        for _ in range(300_000):
            digest = hashlib.sha256(digest).digest()
        times.append(1000 * (time.perf_counter() - t0))
    return round(float(np.median(times)), 1)


def site_map(n_points: int, seed: int = 0) -> np.ndarray:
    """A 60 x 40 m yard: ground, outer walls 5 m high, 12 pillars and boxes, sampled
    uniformly by area with 1 cm noise, about ``n_points`` points."""
    rng = np.random.default_rng(seed)
    surfaces = [  # (origin, edge u, edge v)
        ((-30, -20, 0), (60, 0, 0), (0, 40, 0)),
        ((-30, -20, 0), (60, 0, 0), (0, 0, 5)),
        ((-30, 20, 0), (60, 0, 0), (0, 0, 5)),
        ((-30, -20, 0), (0, 40, 0), (0, 0, 5)),
        ((30, -20, 0), (0, 40, 0), (0, 0, 5)),
    ]
    for x in np.linspace(-22, 22, 6):
        for y in (-8.0, 8.0):
            surfaces += [((x, y, 0), (1, 0, 0), (0, 0, 4)), ((x, y, 0), (0, 1, 0), (0, 0, 4))]
    for x, y in rng.uniform([-25, -15], [25, 15], (10, 2)):
        surfaces += [((x, y, 1.2), (2, 0, 0), (0, 1.5, 0)), ((x, y, 0), (2, 0, 0), (0, 0, 1.2))]
    area = np.array([np.linalg.norm(np.cross(u, v)) for _, u, v in surfaces])
    counts = rng.multinomial(n_points, area / area.sum())
    parts = []
    for (o, u, v), k in zip(surfaces, counts, strict=True):
        a, b = rng.random((2, k, 1))
        parts.append(np.asarray(o) + a * np.asarray(u) + b * np.asarray(v))
    pts = np.vstack(parts)
    return pts + rng.normal(0, 0.01, pts.shape)


def loop_scans(pos: np.ndarray, quat: np.ndarray, site: np.ndarray, every: int = 6) -> FrameScans:
    """What ``scans.npz`` gives the viewer: 1000 points of the site within 20 m of every
    ``every``-th pose, in that pose's body frame (the current-scan overlay)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    frames, parts = np.arange(0, len(pos), every), []
    for k in frames:
        near = site[np.linalg.norm(site[:, :2] - pos[k, :2], axis=1) < 20.0]
        pick = near[rng.choice(len(near), 1000, replace=False)]
        parts.append(Rotation.from_quat(quat[k]).inv().apply(pick - pos[k]).astype(np.float32))
    return FrameScans(frames, np.arange(len(frames) + 1) * 1000, np.vstack(parts))


def loop_run(n: int = 600, site: np.ndarray | None = None) -> RunOutputs:
    """A 40 x 24 m loop at 10 Hz, bridged for 5 s; with ``site``, its scans of it."""
    t = np.arange(n) * 0.1
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.column_stack([20 * np.cos(a), 12 * np.sin(a), np.full(n, 1.2)])
    yaw = a + np.pi / 2
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
    diag = Diagnostics.empty(n)
    diag.status[:] = "certified"
    diag.status[250:300] = "bridged"
    diag.mode[:] = "full"
    scans = None if site is None else loop_scans(pos, quat, site)
    return RunOutputs(
        Path("."), Trajectory(t, pos, quat), None, None, diag, None, None, {}, [], scans
    )


# Injected before the page's own scripts: counts scene renders (clears of the default
# framebuffer; shadow maps and other render targets are bound framebuffers) and rAF callbacks.
_COUNTERS = """(() => {
  const c = window.__paloc = { renders: 0, raf: 0, attributes: null, draws: 0, uploaded: 0 };
  for (const C of [WebGL2RenderingContext, WebGLRenderingContext]) {
    const P = C.prototype, bind = P.bindFramebuffer, clear = P.clear;
    P.bindFramebuffer = function (target, fb) {
      this.__fb = fb;
      return bind.call(this, target, fb);
    };
    P.clear = function (mask) {
      if (!this.__fb) { c.renders++; c.attributes = c.attributes || this.getContextAttributes(); }
      return clear.call(this, mask);
    };
    for (const name of ["drawArrays", "drawElements", "drawArraysInstanced",
                        "drawElementsInstanced"]) {
      const draw = P[name];
      if (draw) P[name] = function (...args) { c.draws++; return draw.apply(this, args); };
    }
    for (const [name, arg] of [["bufferData", 1], ["bufferSubData", 2]]) {
      const upload = P[name];  // vertex data sent to the GPU (a re-sent map would show here)
      P[name] = function (...args) {
        c.uploaded += (args[arg] && args[arg].byteLength) || 0;
        return upload.apply(this, args);
      };
    }
  }
  (function tick() { c.raf++; requestAnimationFrame(tick); })();
})();"""

# Injected instead of _COUNTERS with --per-draw: wall ms per draw call, each made to finish.
_PER_DRAW = """(() => {
  const cost = window.__paloc_cost = {};
  const c = window.__paloc = { renders: 0 };
  const names = { 0: "points", 1: "lines", 4: "triangles", 5: "triangle strip" };
  const P = WebGL2RenderingContext.prototype, bind = P.bindFramebuffer, clear = P.clear;
  P.bindFramebuffer = function (target, fb) { this.__fb = fb; return bind.call(this, target, fb); };
  P.clear = function (mask) { if (!this.__fb) c.renders++; return clear.call(this, mask); };
  const px = new Uint8Array(4);
  for (const name of ["drawArrays", "drawElements", "drawArraysInstanced",
                      "drawElementsInstanced"]) {
    const draw = P[name];
    P[name] = function (...a) {
      const sync = () => this.readPixels(0, 0, 1, 1, this.RGBA, this.UNSIGNED_BYTE, px);
      sync();
      const t0 = performance.now();
      const out = draw.apply(this, a);
      sync();
      const t1 = performance.now();
      sync();
      const alone = performance.now() - t1;
      const n = name.startsWith("drawArrays") ? a[2] : a[1];
      const inst = name.endsWith("Instanced") ? ` x${a[a.length - 1]} instances` : "";
      const key = `${names[a[0]] || a[0]} n=${n}${inst}${this.__fb ? " (offscreen)" : ""}`;
      cost[key] = (cost[key] || 0) + (t1 - t0 - alone);
      return out;
    };
  }
})();"""

# the drawing buffer of the scene's canvas (the largest one): viser's client lowers its pixel
# ratio to 0.75 when the frame rate is low, so under SwiftShader it is 1050 x 645, not the
# page's 1400 x 860
_CANVAS_SIZE = """JSON.stringify([...document.querySelectorAll("canvas")]
  .map(c => [c.width, c.height]).sort((a, b) => b[0] - a[0])[0] || null)"""
GPU = "gpu-process"  # where WebGL runs, SwiftShader included

_RENDERER = """(() => {
  const gl = document.createElement("canvas").getContext("webgl2");
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  return info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
})()"""


def tree_cpu_seconds(pid: int) -> dict[str, float]:
    """User + system CPU seconds of ``pid`` and all its descendants (from /proc), by chromium
    process type (``gpu-process``, ``renderer``, ...; ``browser`` for the main process)."""
    parents: dict[int, int] = {}
    ticks: dict[int, int] = {}
    kinds: dict[int, str] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        parents[int(entry)] = int(fields[1])
        ticks[int(entry)] = int(fields[11]) + int(fields[12])
        kind = re.search(rb"--type=(\S+)", cmdline)  # chromium rewrites its argv as one string
        kinds[int(entry)] = kind.group(1).decode() if kind else "browser"
    tree, frontier = {pid}, [pid]
    while frontier:
        parent = frontier.pop()
        children = [p for p, pp in parents.items() if pp == parent and p not in tree]
        tree.update(children)
        frontier += children
    out: dict[str, float] = {}
    for p in tree & ticks.keys():
        out[kinds[p]] = out.get(kinds[p], 0.0) + ticks[p] / os.sysconf("SC_CLK_TCK")
    return out


@contextlib.contextmanager
def counting_page(url: str, script: str = _COUNTERS):
    """Debian's chromium at WIDTH x HEIGHT with the redraw counters (or ``script``) injected
    before ``url`` loads; yields (DevTools session, the browser process), which is ended on
    the way out."""
    if find_chromium() is None:
        raise SystemExit("no chromium (apt-get install chromium)")
    with Chromium(width=WIDTH, height=HEIGHT, timeout=60) as browser:
        cdp = browser.page
        cdp.call("Page.enable")
        cdp.call("Page.addScriptToEvaluateOnNewDocument", source=script)
        cdp.call("Page.navigate", url=url)
        yield cdp, browser.proc


def mouse_event(cdp, kind: str, x: float, y: float, buttons: int) -> None:
    """A real mouse event with the left button (held while ``buttons`` is 1): what moves
    viser's camera, where events dispatched from inside the page do not."""
    cdp.call(
        "Input.dispatchMouseEvent",
        type=kind,
        x=x,
        y=y,
        button="left",
        buttons=buttons,
        clickCount=1 if kind != "mouseMoved" else 0,
    )


def scene_page(cdp, settle: float):
    """Wait (up to 2 min) for the page's canvas, then ``settle`` seconds for the scene to
    load; returns an evaluator of page expressions."""

    def js(expression: str):
        return cdp.call("Runtime.evaluate", expression=expression)["result"].get("value")

    deadline = time.monotonic() + 120
    while not js("!!document.querySelector('canvas')"):
        if time.monotonic() > deadline:
            raise TimeoutError("no canvas")
        time.sleep(0.5)
    time.sleep(settle)
    return js


def measure(url: str, seconds: float, settle: float, windows: int = 5) -> dict:
    """Redraws per second while the camera is dragged around, and while it is left alone."""
    with counting_page(url) as (cdp, proc):
        js = scene_page(cdp, settle)
        cx, cy = WIDTH / 2, HEIGHT / 2

        def mouse(kind: str, x: float, buttons: int) -> None:
            mouse_event(cdp, kind, x, cy, buttons)

        def window(orbit: bool) -> dict:
            if orbit:
                mouse("mousePressed", cx, 1)
            renders, raf = js("window.__paloc.renders"), js("window.__paloc.raf")
            draws, uploaded = js("window.__paloc.draws"), js("window.__paloc.uploaded")
            cpu0, t0, k = tree_cpu_seconds(proc.pid), time.monotonic(), 0
            while time.monotonic() - t0 < seconds:
                if orbit:  # a drag back and forth, 200 px either side
                    k += 1
                    mouse("mouseMoved", cx + 200 * np.sin(k / 15), 1)
                time.sleep(1 / 60)
            dt = time.monotonic() - t0
            renders = js("window.__paloc.renders") - renders
            raf = js("window.__paloc.raf") - raf
            draws = js("window.__paloc.draws") - draws
            uploaded = js("window.__paloc.uploaded") - uploaded
            cpu1 = tree_cpu_seconds(proc.pid)
            by_kind = {kind: cpu1[kind] - cpu0.get(kind, 0.0) for kind in cpu1}
            cpu = sum(by_kind.values())
            if orbit:
                mouse("mouseReleased", cx, 0)
            time.sleep(0.5)
            return {
                "fps": round(renders / dt, 1),
                "raf_fps": round(raf / dt, 1),
                "cpu_ms_per_frame": round(1000 * cpu / max(renders, 1), 1),
                "cpu_ms_per_frame_by_process": {
                    kind: round(1000 * v / max(renders, 1), 1)
                    for kind, v in sorted(by_kind.items())
                    if v > 0
                },
                "cpu_cores": round(cpu / dt, 2),
                "draw_calls_per_frame": round(draws / max(renders, 1), 1),
                "bytes_uploaded_per_frame": round(uploaded / max(renders, 1)),
                "canvas": json.loads(js(_CANVAS_SIZE)),
            }

        # windows one after the other: the median says what a user sees on this machine
        # at this load; the first windows can still overlap the scene's loading
        orbit = [window(True) for _ in range(windows)]
        idle = window(False)
        return {
            "renderer": js(_RENDERER),
            "antialias": js("window.__paloc.attributes && window.__paloc.attributes.antialias"),
            "fps_orbiting": float(np.median([w["fps"] for w in orbit])),
            "cpu_ms_per_frame": float(np.median([w["cpu_ms_per_frame"] for w in orbit])),
            "gpu_process_ms_per_frame": float(
                np.median([w["cpu_ms_per_frame_by_process"].get(GPU, 0) for w in orbit])
            ),
            "windows": orbit,
            "idle": idle,
        }


def per_draw(url: str, seconds: float, settle: float) -> dict:
    """Wall ms per redraw of each kind of draw call while orbiting (``_PER_DRAW``)."""
    with counting_page(url, script=_PER_DRAW) as (cdp, _):
        js = scene_page(cdp, settle)
        js("for (const k in window.__paloc_cost) delete window.__paloc_cost[k]")
        renders = js("window.__paloc.renders")
        cx, cy = WIDTH / 2, HEIGHT / 2
        mouse_event(cdp, "mousePressed", cx, cy, 1)
        t0, k = time.monotonic(), 0
        while time.monotonic() - t0 < seconds:
            k += 1
            mouse_event(cdp, "mouseMoved", cx + 200 * np.sin(k / 15), cy, 1)
            time.sleep(1 / 60)
        mouse_event(cdp, "mouseReleased", cx, cy, 0)
        renders = max(js("window.__paloc.renders") - renders, 1)
        cost = json.loads(js("JSON.stringify(window.__paloc_cost)"))
        ranked = sorted(cost.items(), key=lambda kv: -kv[1])
        return {
            "redraws": renders,
            "ms_per_redraw_by_draw": {key: round(ms / renders, 2) for key, ms in ranked},
            "ms_per_redraw_all_draws": round(sum(cost.values()) / renders, 1),
        }


def empty_recording(path: Path, seconds: float = 60.0) -> None:
    """A recording with nothing to draw but a timeline (a hidden frame that moves): what
    viser's client costs by itself while it plays a scene."""
    from paloc.viewer.offline_server import offline_server

    with offline_server() as server:
        serializer = server.get_scene_serializer()
        node = server.scene.add_frame("/nothing", show_axes=False)
        for i in range(100):
            serializer.insert_sleep(seconds / 100)
            node.position = (0.01 * i, 0.0, 0.0)
        path.write_bytes(serializer.serialize())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=2_000_000)
    parser.add_argument(
        "--budget", type=int, default=SceneOptions.max_map_points, help="map points sent (0: all)"
    )
    parser.add_argument(
        "--detail",
        type=int,
        default=SceneOptions.max_detail_points,
        help="points of the hidden finer level (0: none)",
    )
    parser.add_argument("--point-size", type=float, default=None, help="m (default: auto)")
    parser.add_argument("--seconds", type=float, default=5.0, help="per window")
    parser.add_argument("--settle", type=float, default=20.0)
    parser.add_argument("--windows", type=int, default=5, help="measurement windows")
    parser.add_argument("--empty", action="store_true", help="an empty animated scene")
    parser.add_argument(
        "--per-draw", action="store_true", help="ms per draw call (each made to finish)"
    )
    parser.add_argument(
        "--option",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="other SceneOptions fields (JSON values), e.g. line_px=4",
    )
    args = parser.parse_args()
    extra = {k: json.loads(v) for k, v in (o.split("=", 1) for o in args.option)}

    load_before = Path("/proc/loadavg").read_text().split()[:3]
    reference = cpu_reference_ms()
    with tempfile.TemporaryDirectory(prefix="paloc-fps-site-") as tmp:
        site = Path(tmp) / "site"
        shutil.copytree(client_dir(), site)
        scene: dict = {"scene": "empty, animated"}
        if args.empty:
            empty_recording(site / "scene.viser")
        else:
            prior = site_map(args.points)
            options = SceneOptions(
                max_map_points=args.budget or len(prior) + 1,
                max_steps=100,
                max_detail_points=args.detail,
                map_point_size=args.point_size,
                **extra,
            )
            info = record_run(
                loop_run(site=prior),
                site / "scene.viser",
                options,
                max_duration=60.0,
                prior_points=prior,
            )
            scene = {
                "map_points": len(prior),
                "points_sent": info.stats.prior_points,
                "detail_points_hidden": info.stats.detail_points,
                "lod_voxel_m": round(info.stats.lod.voxel, 3),
                "ring_points": info.stats.lod.ring_points,
                "file_mb": round(info.bytes / 1e6, 2),
                "point_size_m": args.point_size or "auto",
                "options": extra,
            }
        handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
        handler.log_message = lambda *a: None  # type: ignore[method-assign]
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        try:
            url = playback_url(f"http://127.0.0.1:{httpd.server_address[1]}", "scene.viser")
            if args.per_draw:
                fps = per_draw(url, args.seconds * args.windows, args.settle)
            else:
                fps = measure(url, args.seconds, args.settle, args.windows)
        finally:
            httpd.shutdown()
    print(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "cpus": os.cpu_count(),
                **scene,
                "window": f"{WIDTH}x{HEIGHT}",
                "load_average_before": load_before,
                "load_average_after": Path("/proc/loadavg").read_text().split()[:3],
                "cpu_reference_ms": reference,
                **fps,
            }
        )
    )


if __name__ == "__main__":
    main()
