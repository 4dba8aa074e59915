"""The KISS-ICP front end on the second core: a child process that registers sweeps ahead of
the back end, with results bit for bit those of the same front end run in line.

The front end needs nothing from the back end (``kiss_front_end.py``), so the child can be
given sweeps as soon as they are decoded and work on sweep k+1 while the back end works on
sweep k. The one thing the back end tells it is to start again (``reset``) after sweep k; the
child may have registered later sweeps already, so it keeps the last few it was given,
starts again and registers those once more. Results carry the number of resets they follow
(an epoch), and the stale ones are dropped: whatever the timing, every sweep's result is the
one the in-line front end (``InlineFrontEnd``) gives for the same calls.

The child also computes each frame's share of the assembled map from the back end's deskewed
sweep (``frame_clouds.map_share``): 3 ms a frame that the back end would otherwise spend.

KISS-ICP's and numpy's calls hold the GIL, so a thread would not overlap them: a process does.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import socket
import subprocess
import sys
import threading
from collections import deque
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from paloc.core.arrays import FloatArray
from paloc.engine.config import OdometryConfig
from paloc.engine.frame_clouds import map_share
from paloc.engine.kiss_front_end import FrontEndStep, KissFrontEnd
from paloc.errors import PalocError
from paloc.io.types import ImuData

LOOKAHEAD = 3  # sweeps given to the child before the back end asks for the first of them


class InlineFrontEnd:
    """The front end in this process, each sweep registered when its result is asked for."""

    def __init__(self, front: KissFrontEnd):
        self.front = front
        self.pending: dict[int, tuple[float, FloatArray, FloatArray]] = {}

    def submit(self, seq: int, stamp: float, points: FloatArray, times: FloatArray) -> None:
        self.pending[seq] = (stamp, points, times)

    def result(self, seq: int) -> FrontEndStep:
        return self.front.step(*self.pending.pop(seq))

    def reset(self, after: int) -> None:
        """Start again from an empty local map for the sweeps after ``after``."""
        self.front.reset()

    def map_share(self, seq: int, points: FloatArray, voxel: float, max_points: int) -> np.ndarray:
        return map_share(points, voxel, max_points)

    def begin(self) -> None:
        """A new pass: empty local map, nothing pending."""
        self.pending.clear()
        self.front.reset()

    def close(self) -> None:
        self.pending.clear()


def _serve(conn: Connection) -> None:
    """The child: register each sweep as it arrives; on a reset, start again and register the
    kept sweeps after the given one again, under the new epoch."""
    try:
        front = KissFrontEnd(*conn.recv())
        conn.send(("ready",))
        kept: deque[tuple[int, float, FloatArray, FloatArray]] = deque(maxlen=LOOKAHEAD + 2)
        epoch = 0
        while True:
            msg = conn.recv()
            if msg[0] == "sweep":
                _, seq, stamp, points, times = msg
                kept.append((seq, stamp, points, times))
                conn.send(("step", epoch, seq, front.step(stamp, points, times)))
            elif msg[0] == "reset":
                _, epoch, after = msg
                front.reset()
                for seq, stamp, points, times in list(kept):
                    if seq > after:
                        conn.send(("step", epoch, seq, front.step(stamp, points, times)))
            elif msg[0] == "begin":
                _, epoch = msg
                kept.clear()
                front.reset()
            elif msg[0] == "share":
                _, key, points, voxel, max_points = msg
                conn.send(("share", key, map_share(points, voxel, max_points)))
            else:
                return
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    except BaseException as error:  # reported to the parent, which raises it as its own
        with contextlib.suppress(OSError):
            conn.send(("error", f"{type(error).__name__}: {error}"))


class FrontEndProcess:
    """The front end in a child process, given sweeps ahead (``LOOKAHEAD``)."""

    def __init__(
        self,
        cfg: OdometryConfig,
        T_imu_lidar: FloatArray,
        min_range: float,
        max_range: float,
        imu: ImuData | None,
    ):
        # a fresh interpreter (no forked library threads) started as a module, not by
        # multiprocessing's spawn, which would import the caller's __main__ again
        ours, theirs = socket.socketpair()
        package_root = str(Path(__file__).resolve().parents[2])  # where ``paloc`` imports from
        path = os.environ.get("PYTHONPATH")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "paloc.engine.front_end_process", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
            env={**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [package_root, path]))},
        )
        theirs.close()
        self.conn = Connection(ours.detach())
        self.epoch = 0
        self.ready: dict[int, FrontEndStep] = {}
        self.shares: dict[tuple[int, int], np.ndarray] = {}  # (pass, sweep) -> map share
        self.passes = 0
        self.in_use = False
        self.started: bool | None = None  # None: not yet known
        # a sweep is larger than the socket's buffer, so a send waits until the child reads,
        # which it does between registrations: a thread sends, and the back end goes on
        self.outbox: queue.Queue[tuple[object, ...] | None] = queue.Queue()
        self.send_error: OSError | None = None
        self.sender = threading.Thread(target=self._sending, name="paloc-front-end-send")
        self.sender.daemon = True
        self.sender.start()
        self.outbox.put((cfg, T_imu_lidar, min_range, max_range, imu))

    def _sending(self) -> None:
        while (msg := self.outbox.get()) is not None:
            try:
                self.conn.send(msg)
            except OSError as error:  # the child is gone; the next call says so
                self.send_error = error
                return

    def wait_started(self, timeout: float = 120.0) -> bool:
        """Whether the child came up (imported and built its front end); False when it
        could not, and then the caller runs the front end in line."""
        if self.started is None:
            try:
                self.started = self.conn.poll(timeout) and self.conn.recv() == ("ready",)
            except (EOFError, OSError):
                self.started = False
        return self.started

    def submit(self, seq: int, stamp: float, points: FloatArray, times: FloatArray) -> None:
        self._send(("sweep", seq, stamp, points, times))

    def result(self, seq: int) -> FrontEndStep:
        while seq not in self.ready:
            self._receive()
        return self.ready.pop(seq)

    def map_share(
        self, seq: int, points: FloatArray, voxel: float, max_points: int
    ) -> _PendingShare:
        """The sweep's share of the map, computed by the child: pending until it comes."""
        key = (self.passes, seq)
        self._send(("share", key, points, voxel, max_points))
        return _PendingShare(self, key)

    def _receive(self) -> None:
        """One message from the child: a sweep's result (kept if of this epoch) or a share."""
        try:
            msg = self.conn.recv()
        except (EOFError, OSError) as error:
            raise PalocError(f"the front-end process stopped ({error or 'no reply'})") from None
        if msg[0] == "error":
            raise PalocError(f"front end: {msg[1]}")
        if msg[0] == "share":
            self.shares[msg[1]] = msg[2]
            return
        _, epoch, got, step = msg
        if epoch == self.epoch:
            self.ready[got] = step

    def reset(self, after: int) -> None:
        self.epoch += 1
        self.ready = {s: r for s, r in self.ready.items() if s <= after}
        self._send(("reset", self.epoch, after))

    def begin(self) -> None:
        self.epoch += 1
        self.passes += 1
        self.ready.clear()
        self.shares.clear()  # an earlier pass's: its track was settled, or dropped
        self._send(("begin", self.epoch))

    def _send(self, msg: tuple[object, ...]) -> None:
        if self.send_error is not None:
            raise PalocError(f"the front-end process stopped ({self.send_error})")
        self.outbox.put(msg)

    def close(self) -> None:
        self.outbox.put(("close",))
        self.outbox.put(None)
        self.sender.join(5)
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.sender.join(5)
        self.conn.close()


class _PendingShare:
    """A map share the child is computing (``frame_clouds.PendingCloud``)."""

    def __init__(self, process: FrontEndProcess, key: tuple[int, int]):
        self.process, self.key = process, key

    def ready(self) -> bool:
        while self.key not in self.process.shares and self.process.conn.poll(0):
            self.process._receive()
        return self.key in self.process.shares

    def get(self) -> np.ndarray:
        while self.key not in self.process.shares:
            if self.process.passes != self.key[0]:
                raise PalocError("a map share was asked for after its pass had ended")
            self.process._receive()
        return self.process.shares.pop(self.key)


def can_start_process() -> bool:
    """False inside a daemonic process (which may not have children)."""
    return not mp.current_process().daemon


if __name__ == "__main__":
    _serve(Connection(int(sys.argv[1])))
