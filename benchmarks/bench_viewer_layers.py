"""What each layer of the viewer's scene costs a redraw, in one browser session.

``bench_viewer_fps.py`` measures whole scenes, one chromium per run; on a shared machine two
runs a minute apart differ by more than a layer costs. Here the benchmark's yard (2 M map
points, the 600-pose loop, drawn whole) is served by a live viser server, one headless
chromium with SwiftShader (the flags of ``paloc.viewer.chromium``) orbits it with real
mouse drags, and the layers are hidden and shown from Python between windows: every
configuration is measured ``--rounds`` times, in turn, in the same session, so a change of
load falls on all of them alike. Reported per configuration: the median (and range) of the
chromium processes' CPU ms per redraw, and the redraws per second.

    python benchmarks/bench_viewer_layers.py
    python benchmarks/bench_viewer_layers.py --rounds 5 --seconds 4
    python benchmarks/bench_viewer_layers.py --map-variants   # the map: its points' number
                                                              # against their size

With ``--map-variants`` the configurations are the map drawn as a random subset of its
points (all, a half, a quarter, none) at its own point size and at others, the rest of the
scene as it is: whether a point costs software WebGL per point or per pixel.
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
    scene_page,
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


def layer_configs(scene: RunScene) -> dict[str, list]:
    """CONFIGS as the handles each one hides."""
    nodes = handles(scene)
    return {name: [h for what in hidden for h in nodes[what]] for name, hidden in CONFIGS.items()}


def map_variant_configs(server, scene: RunScene, seed: int = 0) -> dict[str, list]:
    """The map replaced by subsets of its points at several sizes, one shown at a time."""
    shown = scene.layers["Prior map (height)"][0]
    points, colours = np.asarray(shown.points), np.asarray(shown.colors)
    size, n = float(shown.point_size), len(points)
    rng = np.random.default_rng(seed)
    variants = {}
    for count, point_size in [
        (n, size), (n, 0.01), (n, size / 2), (n // 2, size), (n // 2, size * 2**0.5),
        (n // 4, size),
    ]:  # fmt: skip
        pick = rng.choice(n, count, replace=False)
        variants[f"{count} points of {point_size:.3f} m"] = server.scene.add_point_cloud(
            f"/variants/{count}_{point_size:.3f}",
            points[pick],
            colours[pick],
            point_size=point_size,
            precision="float32",
            point_shading="flat",
            visible=False,
        )
    every = [shown, *variants.values()]
    configs = {name: [h for h in every if h is not v] for name, v in variants.items()}
    configs["no map"] = every
    return configs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=2_000_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=3.0, help="per window")
    parser.add_argument("--settle", type=float, default=10.0)
    parser.add_argument("--map-variants", action="store_true", help="map points vs their size")
    args = parser.parse_args()
    import viser

    load_before = Path("/proc/loadavg").read_text().split()[:3]
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    site = site_map(args.points)
    run = loop_run(site=site)
    scene = RunScene(server, run, SceneOptions(max_steps=100), site)
    scene.show_until(len(run.trajectory) - 1)
    configs = map_variant_configs(server, scene) if args.map_variants else layer_configs(scene)
    toggled = {id(h): h for hs in configs.values() for h in hs}.values()
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in configs}
    # the pixel ratio pinned at the 0.75 the client settles on under SwiftShader: left to
    # adapt, it rises after the light configurations and the next one is drawn larger
    url = f"http://127.0.0.1:{server.get_port()}/?fixedDpr=0.75"
    with counting_page(url, "paloc-layers-") as (cdp, proc):
        js = scene_page(cdp, args.settle)
        cx, cy, k = WIDTH / 2, HEIGHT / 2, 0

        def mouse(kind: str, x: float, buttons: int) -> None:
            mouse_event(cdp, kind, x, cy, buttons)

        for _ in range(args.rounds):
            for name, hidden in configs.items():
                hidden_ids = {id(h) for h in hidden}
                for h in toggled:
                    h.visible = id(h) not in hidden_ids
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
