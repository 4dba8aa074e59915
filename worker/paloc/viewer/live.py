"""The run's scene in a live viser server, with a frame slider and a play checkbox.

A live server has no timeline widget (only recordings get one), so time is a "Frame" slider;
"Playing" advances it from a background thread at the run's own pace times "Speed". The
frame's diagnostics (certification, map factor) are shown under the slider, "Colour by"
switches the trajectory between the certification and a per-frame value, the legend follows
it, and each layer can be hidden.
"""

from __future__ import annotations

import threading

import numpy as np

from paloc.viewer.run_outputs import RunOutputs
from paloc.viewer.scene import RunScene
from paloc.viewer.scene_options import SceneOptions
from paloc.viewer.slam_overlay import SlamOverlay

TICK = 0.1  # s between play steps


def frame_summary(run: RunOutputs, k: int) -> str:
    """Markdown lines about pose ``k``: time, position, map-factor mode, ratios, sigma."""
    t = run.trajectory.timestamps[k] - run.trajectory.timestamps[0]
    d = run.diagnostics
    xyz = ", ".join(f"{v:.2f}" for v in run.trajectory.positions[k])
    parts = [f"**frame {k}** t = {t:.1f} s", f"xyz = ({xyz}) m"]
    if d.status[k]:
        reason = f" ({d.status_reason[k]})" if d.status_reason[k] else ""
        parts.append(f"status: {d.status[k]}{reason}")
    parts.append(f"map factor: {d.mode[k] or '-'}")
    if np.isfinite(d.ratios[k]).all():
        s = ", ".join(f"{v:.2f}" for v in d.ratios[k])
        parts.append(f"s_xyz = ({s})" + (f" flagged {d.flagged[k]}" if d.flagged[k] else ""))
    if run.covariance is not None:
        sigma = np.sqrt(np.clip(np.diag(run.covariance[k])[3:], 0.0, None)) * 100
        if np.isfinite(sigma).all():
            parts.append("σ_xyz = (" + ", ".join(f"{v:.1f}" for v in sigma) + ") cm")
    return "  \n".join(parts)


class LiveViewer:
    def __init__(
        self,
        run: RunOutputs,
        host: str = "127.0.0.1",
        port: int = 8080,
        options: SceneOptions | None = None,
        prior_points: np.ndarray | None = None,
        slam: SlamOverlay | None = None,
    ):
        import viser

        self.run = run
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.scene = RunScene(self.server, run, options, prior_points, slam)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        n = len(run)
        gui = self.server.gui
        self.slider = gui.add_slider("Frame", min=0, max=n - 1, step=1, initial_value=n - 1)
        self.playing = gui.add_checkbox("Playing", False)
        self.speed = gui.add_slider("Speed", min=0.25, max=8.0, step=0.25, initial_value=1.0)
        self.info = gui.add_markdown(frame_summary(run, n - 1))
        self.colour = gui.add_dropdown(
            "Colour by", self.scene.colourings, initial_value=self.scene.colouring.name
        )
        with gui.add_folder("Legend", expand_by_default=False):  # also drawn over the view
            self.legend = gui.add_markdown(self.scene.legend().markdown())
        if any(self.scene.stats.origin):
            origin = ", ".join(f"{v:.0f}" for v in self.scene.stats.origin)
            gui.add_markdown(f"scene drawn relative to ({origin}) m")
        if self.scene.stats.prior_points:
            # the map is sent decimated (a point budget); this shows it whole where one looks
            near = gui.add_button("Full map detail around the view")
            near.on_click(lambda event: self.detail_near(event.client))
        with gui.add_folder("Layers", expand_by_default=False):
            for label, handles in self.scene.layers.items():
                box = gui.add_checkbox(label, all(h.visible for h in handles))
                box.on_update(lambda _, hs=handles, b=box: self._set_visible(hs, b.value))
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.colour.on_update(lambda _: self.colour_by(str(self.colour.value)))
        self.playing.on_update(lambda _: self._on_play())
        self.show(n - 1)
        self._thread = threading.Thread(target=self._play_loop, name="paloc-view", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    def show(self, k: int) -> None:
        with self._lock:
            self.scene.show_until(k)
            self.info.content = frame_summary(self.run, self.scene.k)

    def colour_by(self, name: str) -> None:
        with self._lock:
            self.scene.colour_by(name)
            self.legend.content = self.scene.legend().markdown()

    def detail_near(self, client) -> int:
        """Full map detail around the point ``client``'s camera looks at."""
        with self._lock:
            return self.scene.detail_near(np.asarray(client.camera.look_at))

    @staticmethod
    def _set_visible(handles: list, visible: bool) -> None:
        for h in handles:
            h.visible = visible

    def _on_play(self) -> None:
        if self.playing.value and self.slider.value >= len(self.run) - 1:
            self.slider.value = 0  # play again from the start

    def _play_loop(self) -> None:
        stamps = self.run.trajectory.timestamps
        while not self._stop.wait(TICK):
            if not self.playing.value:
                continue
            k = int(self.slider.value)
            t_next = stamps[k] + TICK * float(self.speed.value)
            nxt = max(k + 1, int(np.searchsorted(stamps, t_next, side="right")) - 1)
            if nxt >= len(stamps) - 1:
                self.slider.value = len(stamps) - 1
                self.playing.value = False
            else:
                self.slider.value = nxt

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
