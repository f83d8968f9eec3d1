"""Episode player: animate a stored robot trajectory for one client, in its own thread.

Used for the replay of a demonstration and, later, for the evaluation session's episodes. Frames
are sent at a steady rate inside ``client.atomic()`` with a ``client.flush()`` each, so they
arrive evenly spaced; the trajectory is interpolated between its control steps for smoothness.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np
import viser
import viser.transforms as tf

from server.scene.scene_math import interpolate_poses

log = logging.getLogger(__name__)


class EpisodePlayer:
    """Plays robot poses ``(T, 3)`` (x, y, yaw), one every ``dt`` seconds, on a scene node.

    Args:
        client: the viewer to animate for.
        robot: the node (usually a frame) that is moved; z stays ``z``.
        poses: ``(T, 3)`` poses in metres and radians.
        dt: seconds between poses (0.2 s for the navstudy robot).
        fps: frames per second sent to the client.
        time_scale: >1 plays faster than real time (tests only; participants see real speed).
        trail: scene name of a line drawn behind the robot, or None for no trail.
        on_done: called from the player thread with ``True`` when the end was reached (also
            after :meth:`skip`), ``False`` when stopped early.

    While it plays, :attr:`speedup` (1, 2, 4: the participant's fast-forward) may change and
    :meth:`skip` jumps to the end; :attr:`watched` then says how the replay was seen.
    """

    def __init__(self, client: viser.ClientHandle, robot: viser.SceneNodeHandle,
                 poses: np.ndarray, dt: float, *, fps: float = 20.0, time_scale: float = 1.0,
                 z: float = 0.0, trail: str | None = None,
                 trail_color: tuple[int, int, int] = (230, 120, 20),
                 on_done: Callable[[bool], None] | None = None) -> None:
        poses = np.asarray(poses, np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 1:
            raise ValueError(f"poses must have shape (T, 3) with T >= 1, got {poses.shape}")
        if dt <= 0 or fps <= 0 or time_scale <= 0:
            raise ValueError("dt, fps and time_scale must be positive")
        self.client, self.robot, self.poses, self.dt = client, robot, poses, dt
        self.fps, self.time_scale, self.z = fps, time_scale, z
        self.trail, self.trail_color, self.on_done = trail, trail_color, on_done
        self._stop = threading.Event()
        self._skip = threading.Event()
        self._thread: threading.Thread | None = None
        self.finished = False
        self.speedup = 1.0  # participant's fast-forward, on top of time_scale
        self.max_speedup = 1.0  # the fastest speed-up any frame was played at
        self.skipped = False

    @property
    def duration(self) -> float:
        """Trajectory length in (simulated) seconds."""
        return self.dt * (len(self.poses) - 1)

    def frame_times(self) -> np.ndarray:
        """Simulated time of every frame, ending exactly on the last pose."""
        step = self.time_scale / self.fps
        times = np.arange(0.0, self.duration, step)
        return np.append(times, self.duration)

    def start(self) -> EpisodePlayer:
        self._thread = threading.Thread(target=self._run, name="episode-player", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop early (the ``on_done`` callback still runs, with ``False``)."""
        self._stop.set()

    def skip(self) -> None:
        """Jump to the end: the last pose and the whole trail are shown, ``on_done(True)``."""
        self.skipped = True
        self._skip.set()

    @property
    def watched(self) -> str:
        """How the replay was seen: ``full`` (real speed to the end), ``fast`` (to the end,
        partly fast-forwarded) or ``skipped`` (the rest jumped over)."""
        if self.skipped:
            return "skipped"
        return "full" if self.max_speedup <= 1.0 else "fast"

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _show(self, pose: np.ndarray, trail: np.ndarray | None) -> None:
        with self.client.atomic():
            self.robot.position = (float(pose[0]), float(pose[1]), self.z)
            self.robot.wxyz = tf.SO3.from_z_radians(float(pose[2])).wxyz
            if trail is not None and self.trail is not None and len(trail) >= 2:
                xyz = np.column_stack([trail, np.full(len(trail), 0.015)])
                self.client.scene.add_line_segments(
                    self.trail, np.stack([xyz[:-1], xyz[1:]], axis=1), self.trail_color,
                    thickness=0.04)
        self.client.flush()

    def _trail_until(self, t: float, pose: np.ndarray) -> np.ndarray | None:
        """Control-step poses up to simulated time ``t`` (plus ``pose`` between two steps)."""
        if self.trail is None:
            return None
        n = min(int(t / self.dt + 1e-9) + 1, len(self.poses))
        trail = self.poses[:n, :2]
        if not np.allclose(trail[-1], pose[:2]):
            trail = np.vstack([trail, pose[None, :2]])
        return trail

    def _run(self) -> None:
        # Simulated time advances by (time_scale x speedup) / fps per frame; the speed-up is
        # read every frame, so fast-forward applies from the next frame on.
        period = 1.0 / self.fps
        t_sim, k = 0.0, 0
        t0 = time.monotonic()
        completed = False
        try:
            while not self._stop.is_set():
                if self._skip.is_set():
                    t_sim = self.duration
                pose = interpolate_poses(self.poses, self.dt, np.array([t_sim]))[0]
                self._show(pose, self._trail_until(t_sim, pose))
                if t_sim >= self.duration:
                    completed = True
                    break
                # Sleep to the frame's wall-clock slot (no drift from send time).
                k += 1
                delay = t0 + k * period - time.monotonic()
                if delay > 0 and self._wait(delay):
                    if self._stop.is_set():
                        break
                speedup = max(1.0, float(self.speedup))
                if not self._skip.is_set():
                    self.max_speedup = max(self.max_speedup, speedup)
                t_sim += self.time_scale * speedup * period
                if t_sim > self.duration - 1e-9:  # no extra frame from rounding
                    t_sim = self.duration
        except Exception:  # a client that disconnects mid-replay must not kill the server
            log.exception("episode player stopped by an error")
        self.finished = completed
        if self.on_done is not None:
            try:
                self.on_done(completed)
            except Exception:
                log.exception("episode player on_done callback failed")

    def _wait(self, delay: float) -> bool:
        """Sleep ``delay`` s; True early when stopped or skipped."""
        deadline = time.monotonic() + delay
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            if self._stop.wait(min(left, 0.05)) or self._skip.is_set():
                return True
