"""Frame rate of the 3D viewer on a large prior map, in headless Chromium with software WebGL.

A synthetic site (ground, walls, pillars, boxes; ``--points`` points, 2 M by default) and a
loop trajectory through it are recorded to a ``.viser`` file with the viewer's level of
detail (``--budget`` map points sent), served with viser's client, and opened at 1400x900 in
Debian's chromium with SwiftShader (the flags of ``paloc.viewer.screenshot``). While the
camera is orbited by pointer drags (so the client redraws every frame), requestAnimationFrame
callbacks are counted in ``--windows`` windows of ``--seconds``; the median count per second
is the frame rate the user sees. ``--budget 0`` sends the whole map, for comparison.

    python benchmarks/bench_viewer_fps.py                       # 2 M points, default budget
    python benchmarks/bench_viewer_fps.py --budget 0            # the whole map
"""

from __future__ import annotations

import argparse
import functools
import http.server
import json
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from paloc.core.trajectory import Trajectory
from paloc.viewer.client import client_dir, playback_url
from paloc.viewer.recording import record_run
from paloc.viewer.run_outputs import Diagnostics, RunOutputs
from paloc.viewer.scene_options import SceneOptions
from paloc.viewer.screenshot import FLAGS, find_chromium, open_page

WIDTH, HEIGHT = 1400, 900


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


def loop_run(n: int = 600) -> RunOutputs:
    t = np.arange(n) * 0.1
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.column_stack([20 * np.cos(a), 12 * np.sin(a), np.full(n, 1.2)])
    yaw = a + np.pi / 2
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
    diag = Diagnostics.empty(n)
    diag.status[:] = "certified"
    diag.status[250:300] = "bridged"
    diag.mode[:] = "full"
    return RunOutputs(Path("."), Trajectory(t, pos, quat), None, None, diag, None, None, {}, [])


# Counts requestAnimationFrame callbacks; in "orbit" mode each callback also drags the camera
# (pointer events on the canvas, as a held mouse button), so the client redraws every frame
# and the count is its frame rate. Driven from inside the page: no round trip per frame.
_ORBIT = """(() => {
  const c = document.querySelector("canvas"), r = c.getBoundingClientRect();
  const cx = r.left + r.width / 2, cy = r.top + r.height / 2;
  const ev = (type, x, buttons) => c.dispatchEvent(new PointerEvent(type, { clientX: x,
    clientY: cy, pointerId: 1, pointerType: "mouse", isPrimary: true, button: 0, buttons,
    bubbles: true, cancelable: true }));
  window.__n = 0; window.__moves = 0; window.__mode = "idle";
  let down = false, k = 0;
  (function tick() {
    window.__n++;
    if (window.__mode === "orbit") {
      if (!down) { ev("pointerdown", cx, 1); down = true; }
      k++; window.__moves++;
      ev("pointermove", cx + 150 * Math.sin(k / 20), 1);
    } else if (down) { ev("pointerup", cx, 0); down = false; }
    requestAnimationFrame(tick);
  })();
  return 0;
})()"""


def measure(url: str, seconds: float, settle: float, windows: int = 5) -> dict:
    """Frames per second while the camera is dragged around, and while it is left alone."""
    chromium = find_chromium()
    if chromium is None:
        raise SystemExit("no chromium (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="paloc-fps-") as profile:
        proc = subprocess.Popen(
            [
                chromium,
                *FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={WIDTH},{HEIGHT}",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            cdp = open_page(Path(profile), proc, 60)
            cdp.call(
                "Emulation.setDeviceMetricsOverride",
                width=WIDTH,
                height=HEIGHT,
                deviceScaleFactor=1,
                mobile=False,
            )
            cdp.call("Page.navigate", url=url)
            deadline = time.monotonic() + 120
            while not cdp.call("Runtime.evaluate", expression="!!document.querySelector('canvas')")[
                "result"
            ].get("value"):
                if time.monotonic() > deadline:
                    raise TimeoutError("no canvas")
                time.sleep(0.5)
            time.sleep(settle)
            cdp.call("Runtime.evaluate", expression=_ORBIT)

            def fps(mode: str) -> float:
                cdp.call("Runtime.evaluate", expression=f"window.__mode = '{mode}'; 0")
                time.sleep(1.0)  # let the mode take hold
                start = cdp.call("Runtime.evaluate", expression="window.__n")["result"]["value"]
                t0 = time.monotonic()
                time.sleep(seconds)
                end = cdp.call("Runtime.evaluate", expression="window.__n")["result"]["value"]
                return (end - start) / (time.monotonic() - t0)

            # windows one after the other: the median says what a user sees on this machine
            # at this load; the first windows can still overlap the scene's loading
            orbit = [round(fps("orbit"), 1) for _ in range(windows)]
            moved = cdp.call("Runtime.evaluate", expression="window.__moves")["result"]["value"]
            return {
                "fps_orbiting": float(np.median(orbit)),
                "fps_orbiting_windows": orbit,
                "fps_idle": round(fps("idle"), 1),
                "pointer_moves": moved,
            }
        finally:
            proc.terminate()
            proc.wait(10)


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
    parser.add_argument("--settle", type=float, default=30.0)
    parser.add_argument("--windows", type=int, default=5, help="measurement windows")
    args = parser.parse_args()

    prior = site_map(args.points)
    with tempfile.TemporaryDirectory(prefix="paloc-fps-site-") as tmp:
        site = Path(tmp) / "site"
        shutil.copytree(client_dir(), site)
        budget = args.budget or len(prior) + 1
        options = SceneOptions(
            max_map_points=budget,
            max_steps=100,
            max_detail_points=args.detail,
            map_point_size=args.point_size,
        )
        info = record_run(
            loop_run(), site / "scene.viser", options, max_duration=60.0, prior_points=prior
        )
        handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
        handler.log_message = lambda *a: None  # type: ignore[method-assign]
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        try:
            url = playback_url(f"http://127.0.0.1:{httpd.server_address[1]}", "scene.viser")
            fps = measure(url, args.seconds, args.settle, args.windows)
        finally:
            httpd.shutdown()
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d"),
                "map_points": len(prior),
                "points_sent": info.stats.prior_points,
                "detail_points_hidden": info.stats.detail_points,
                "lod_voxel_m": round(info.stats.lod.voxel, 3),
                "ring_points": info.stats.lod.ring_points,
                "file_mb": round(info.bytes / 1e6, 2),
                "point_size_m": args.point_size or "auto",
                "window": f"{WIDTH}x{HEIGHT}",
                "load_average": load,
                **fps,
            }
        )
    )


if __name__ == "__main__":
    main()
