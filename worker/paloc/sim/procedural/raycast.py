"""Casting rays into a procedural world: the static meshes, glass panes and walking people.

``WorldRaycaster`` has the ``Raycaster.cast`` interface (t_hit, normal, albedo, geometry) and is
*timed* (people move, so it takes each ray's time) and *keyed* (glass is random per ray, seeded
per sweep / TLS chunk, never by call order or threads). A ray first gets its nearest opaque hit
(one open3d cast of the static world without glass, plus the people at the ray's time); then the
glass panes in front of that hit are visited in order: a pane returns the ray with probability
``glass_return`` (the sensor sees the glass), otherwise the ray goes through it. So most rays see
what is behind a window, some see the pane, and the map (TLS, its own probability) does too.
Geometry ids: 0..S-1 static parts, S..S+G-1 glass panes, S+G.. people, S+G+P a miss.
"""

from __future__ import annotations

import numpy as np

from paloc.sim.procedural.people import Walker, person_hits
from paloc.sim.raycaster import Raycaster
from paloc.sim.scene_types import Part, Scene

MAX_PANES = 4  # panes one ray can pass


class WorldRaycaster:
    timed = True
    keyed = True

    def __init__(
        self,
        scene: Scene,
        which: str,
        glass_return: float,
        seed: int,
        stream: int,
        people: list[Walker] | None = None,
    ):
        parts = scene.parts_in(which)
        glass = [p for p in parts if p.name.startswith("glass:")]
        opaque = [p for p in parts if not p.name.startswith("glass:")]
        self.opaque = Raycaster(scene, which, parts=opaque)
        self.glass = Raycaster(scene, which, parts=glass) if glass else None
        self.people = list(people or [])
        self.glass_return = float(glass_return)
        self.seed, self.stream = int(seed), int(stream)
        self.prefix: tuple[int, ...] = ()
        self.parts: list[Part] = opaque + glass
        self.names = [p.name for p in self.parts] + [f"person{i}" for i in range(len(self.people))]
        person_albedo = [w.albedo for w in self.people]
        self.albedo = np.asarray([p.albedo for p in self.parts] + person_albedo + [0.0])
        self.n_static, self.n_glass = len(opaque), len(glass)
        self.stats = {"rays": 0, "glass_in_front": 0, "glass_returned": 0, "people": 0}

    @property
    def first_person(self) -> int:
        return self.n_static + self.n_glass

    def cast(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        times: np.ndarray | None = None,
        key: tuple[int, ...] | None = None,
    ) -> dict[str, np.ndarray]:
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        h = self.opaque.cast(o, d)
        t, normal, geom = h["t_hit"], h["normal"], h["geometry"]
        miss = len(self.names)
        geom = np.where(geom >= self.n_static, miss, geom)
        if self.people and times is not None:
            for i, w in enumerate(self.people):
                tp, npn = person_hits(w, o, d, np.asarray(times, dtype=np.float64))
                closer = tp < t
                t = np.where(closer, tp, t)
                normal = np.where(closer[:, None], npn, normal)
                geom = np.where(closer, self.first_person + i, geom)
                self.stats["people"] += int(closer.sum())
        if self.glass is not None:
            rng = np.random.default_rng([self.seed, self.stream, *self.prefix, *(key or (0,))])
            start = np.zeros(len(o))
            active = np.arange(len(o))
            for _ in range(MAX_PANES):
                if len(active) == 0:
                    break
                g = self.glass.cast(o[active] + d[active] * start[active, None], d[active])
                tg = g["t_hit"] + start[active]
                front = np.isfinite(g["t_hit"]) & (tg < t[active])
                idx = active[front]
                self.stats["glass_in_front"] += len(idx)
                back = rng.random(len(idx)) < self.glass_return
                ret = idx[back]
                t[ret] = tg[front][back]
                normal[ret] = g["normal"][front][back]
                geom[ret] = self.n_static + g["geometry"][front][back]
                self.stats["glass_returned"] += len(ret)
                passed = idx[~back]
                start[passed] = tg[front][~back] + 1e-4
                active = passed
        self.stats["rays"] += len(o)
        return {"t_hit": t, "normal": normal, "albedo": self.albedo[geom], "geometry": geom}
