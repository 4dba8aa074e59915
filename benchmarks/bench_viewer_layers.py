"""What each layer of the viewer's scene costs a redraw, in one browser session.

``bench_viewer_fps.py`` measures whole scenes, one chromium per run; on a shared machine two
runs a minute apart differ by more than a layer costs. Here the benchmark's yard (2 M map
points, the 600-pose loop, drawn whole) is served by a live viser server, one headless
chromium with SwiftShader (the flags of ``paloc.viewer.screenshot``) orbits it with real
mouse drags, and the layers are hidden and shown from Python between windows: every
configuration is measured ``--rounds`` times, in turn, in the same session, so a change of
load falls on all of them alike. Reported per configuration: the median (and range) of the
chromium processes' CPU ms per redraw, and the redraws per second.

    python benchmarks/bench_viewer_layers.py
    python benchmarks/bench_viewer_layers.py --rounds 5 --seconds 4
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import time
from pathlib import Path

import numpy as np
from bench_viewer_fps import (
    HEIGHT,
    WIDTH,
    counting_page,
    loop_run,
    mouse_event,
    site_map,
    tree_cpu_seconds,
)

from paloc.viewer.scene import RunScene
from paloc.viewer.scene_geometry import prefix_blocks
from paloc.viewer.scene_options import SceneOptions

# what each configuration hides; "everything" leaves viser's client with nothing to draw
CONFIGS = {
    "whole scene": (),
    "without the map": ("map",),
    "without the trajectory": ("trajectory",),
    "without the grid's lines": ("grid lines",),
    "without the grid's dots": ("grid dots",),
    "without the body's axes": ("body",),
    "without the map axes": ("map axes",),
    "without the current scan": ("scan",),
    "everything hidden": (
        "map",
        "trajectory",
        "grid lines",
        "grid dots",
        "body",
        "map axes",
        "scan",
    ),
}


def handles(scene: RunScene) -> dict[str, list]:
    """The scene's visible nodes by what CONFIGS calls them."""
    drawn = set(prefix_blocks(scene.stats.steps))
    return {
        "map": scene.layers["Prior map (height)"],
        "trajectory": [h for block, h in scene._blocks.items() if block in drawn],
        "grid lines": scene.layers["Grid"][:1],
        "grid dots": scene.layers["Grid"][1:],
        "body": [scene.body],
        "map axes": scene.layers["Map axes"],
        "scan": scene.layers.get("Current scan", []),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=2_000_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=3.0, help="per window")
    parser.add_argument("--settle", type=float, default=10.0)
    args = parser.parse_args()
    import viser

    load_before = Path("/proc/loadavg").read_text().split()[:3]
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    site = site_map(args.points)
    run = loop_run(site=site)
    scene = RunScene(server, run, SceneOptions(max_steps=100), site)
    scene.show_until(len(run.trajectory) - 1)
    nodes = handles(scene)
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in CONFIGS}
    # the pixel ratio pinned at the 0.75 the client settles on under SwiftShader: left to
    # adapt, it rises after the light configurations and the next one is drawn larger
    url = f"http://127.0.0.1:{server.get_port()}/?fixedDpr=0.75"
    with counting_page(url, "paloc-layers-") as (cdp, proc):

        def js(expression: str):
            return cdp.call("Runtime.evaluate", expression=expression)["result"].get("value")

        deadline = time.monotonic() + 120
        while not js("!!document.querySelector('canvas')"):
            if time.monotonic() > deadline:
                raise TimeoutError("no canvas")
            time.sleep(0.5)
        time.sleep(args.settle)
        cx, cy, k = WIDTH / 2, HEIGHT / 2, 0

        def mouse(kind: str, x: float, buttons: int) -> None:
            mouse_event(cdp, kind, x, cy, buttons)

        for _ in range(args.rounds):
            for name, hidden in CONFIGS.items():
                for what, hs in nodes.items():
                    for h in hs:
                        h.visible = what not in hidden
                time.sleep(1.0)
                x = cx + 200 * np.sin(k / 15)
                mouse("mousePressed", x, 1)
                renders = js("window.__paloc.renders")
                cpu0, t0 = sum(tree_cpu_seconds(proc.pid).values()), time.monotonic()
                while time.monotonic() - t0 < args.seconds:
                    k += 1  # a drag back and forth, 200 px either side
                    x = cx + 200 * np.sin(k / 15)
                    mouse("mouseMoved", x, 1)
                    time.sleep(1 / 60)
                dt = time.monotonic() - t0
                renders = js("window.__paloc.renders") - renders
                cpu = sum(tree_cpu_seconds(proc.pid).values()) - cpu0
                mouse("mouseReleased", x, 0)
                results[name].append((1000 * cpu / max(renders, 1), renders / dt))
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()
    summary = {}
    for name, rows in results.items():
        ms, fps = np.array(rows).T
        summary[name] = {
            "cpu_ms_per_redraw": round(float(np.median(ms)), 1),
            "range": [round(float(ms.min()), 1), round(float(ms.max()), 1)],
            "fps": round(float(np.median(fps)), 1),
        }
    print(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "map_points_drawn": scene.stats.prior_points,
                "trajectory_segments": len(run.trajectory) - 1,
                "load_average_before": load_before,
                "load_average_after": Path("/proc/loadavg").read_text().split()[:3],
                "rounds": args.rounds,
                "configs": summary,
            }
        )
    )


if __name__ == "__main__":
    main()
