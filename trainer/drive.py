"""Drive a real robot with an exported policy (seed paper, "Real-World Experiment").

A tracking system (motion capture, a ROS 2 node) writes the robot's and the person's poses as
JSON lines; :func:`run` answers with ``(v, omega)`` commands as JSON lines at the policy's
5 Hz. The observation is built by ``sim``'s own sensing (:class:`sim.sensing.NumpyBackend`) from
the tracked poses and the layout's walls and furniture, exactly as in training; the goal test
is the world's (:class:`sim.world.NavWorld`: the robot's centre within the goal radius).

The schema is in ``docs/drive.md``. In short, one line in::

    {"t": 1765900000.12, "robot": {"x": 0.5, "y": 1.0, "yaw": 0.0},
     "human": {"x": 3.0, "y": 2.0, "yaw": 3.14}}

and, every 0.2 s, one line out::

    {"t": ..., "v": 0.2, "omega": -0.1, "status": "drive", "pose_t": ..., "goal_distance": ...}

The robot is stopped (a last line with ``v = omega = 0``) and the program ends on bad input,
on stale input (a pose older than ``stale_ms`` by the shared clock), at the goal, on a
collision the sensing reports, and when the input ends.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import IO, Any

import numpy as np

from sim.config import NavConfig
from sim.geometry import disc_disc_distance
from sim.layout import Layout
from sim.robot import CONTROL_HZ, DT
from sim.sensing import NumpyBackend

STALE_MS_DEFAULT = 500.0


class Status(StrEnum):
    """What a command line says about the robot."""

    WAITING = "waiting"  # no pose yet: standing still
    DRIVE = "drive"  # the policy's command
    GOAL = "goal"  # reached: stopped, the end
    STALE = "stale"  # the newest pose is too old: stopped, the end
    BAD_INPUT = "bad_input"  # a line that is not a pose message: stopped, the end
    COLLISION = "collision"  # the sensing reports contact: stopped, the end
    END_OF_INPUT = "end_of_input"  # the tracker closed the stream: stopped, the end


FINAL = {Status.GOAL: 0, Status.END_OF_INPUT: 0, Status.BAD_INPUT: 2, Status.STALE: 3,
         Status.COLLISION: 4}  # the exit code of each way to stop


class BadInput(ValueError):
    """A line that is not a pose message; the text says what is wrong."""


@dataclass(frozen=True)
class PoseMessage:
    t: float  # seconds, the clock the drive shares with the tracker
    robot: np.ndarray  # (3,) x, y, yaw
    human: np.ndarray  # (3,) x, y, facing


def _pose(obj: Any, name: str) -> np.ndarray:
    if not isinstance(obj, dict):
        raise BadInput(f"{name}: expected an object with x, y, yaw; got {obj!r}")
    out = []
    for key in ("x", "y", "yaw"):
        value = obj.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise BadInput(f"{name}.{key}: expected a finite number, got {value!r}")
        out.append(float(value))
    return np.array(out)


def parse_line(line: str) -> PoseMessage:
    """One input line as a :class:`PoseMessage`, or :class:`BadInput` naming what is wrong."""
    try:
        msg = json.loads(line)
    except json.JSONDecodeError as err:
        raise BadInput(f"not JSON: {err.msg} at column {err.colno}") from None
    if not isinstance(msg, dict):
        raise BadInput(f"expected a JSON object, got {type(msg).__name__}")
    t = msg.get("t")
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise BadInput(f"t: expected a finite timestamp in seconds, got {t!r}")
    return PoseMessage(float(t), _pose(msg.get("robot"), "robot"), _pose(msg.get("human"),
                                                                          "human"))


@dataclass
class Driver:
    """The policy, the layout and the goal: a command for the newest pose at a given time.

    Args:
        policy: ``(N, D) float32 -> (N, 2)`` (an exported TorchScript policy).
        layout: the room the robot drives in (its walls and furniture feed the observation).
        goal: ``(x, y)`` in the layout's frame.
        stale_ms: a pose older than this is not driven on.
    """

    policy: Callable[[np.ndarray], np.ndarray]
    layout: Layout
    goal: np.ndarray
    stale_ms: float = STALE_MS_DEFAULT
    config: NavConfig = field(default_factory=NavConfig)

    def __post_init__(self) -> None:
        self.goal = np.asarray(self.goal, np.float64).reshape(2)
        self.sensing = NumpyBackend(self.layout, self.config)

    def observe(self, msg: PoseMessage) -> tuple[np.ndarray, bool]:
        """The policy's observation of the tracked poses (sim's sensing) and the contact flag."""
        s = self.sensing.sense(msg.robot[None], msg.human[None], self.goal[None])
        return s.obs.astype(np.float32), bool(s.collided[0])

    def command(self, msg: PoseMessage | None, now: float) -> dict[str, Any]:
        """The command line for the newest pose ``msg`` at time ``now`` (the shared clock)."""
        if msg is None:
            return stop(Status.WAITING, now)
        age_ms = (now - msg.t) * 1000.0
        if age_ms > self.stale_ms:
            return stop(Status.STALE, now, pose_t=msg.t,
                        reason=f"the newest pose is {age_ms:.0f} ms old (limit {self.stale_ms:g} "
                               f"ms)")
        dist = float(disc_disc_distance(msg.robot, self.goal))
        if dist <= self.config.goal_radius:
            return stop(Status.GOAL, now, pose_t=msg.t, goal_distance=round(dist, 4))
        obs, collided = self.observe(msg)
        if collided:
            return stop(Status.COLLISION, now, pose_t=msg.t, goal_distance=round(dist, 4),
                        reason="the robot touches a wall, furniture or the person")
        v, omega = (float(a) for a in np.asarray(self.policy(obs), np.float64).reshape(2))
        return {"t": now, "v": v, "omega": omega, "status": Status.DRIVE, "pose_t": msg.t,
                "goal_distance": round(dist, 4)}


def stop(status: Status, now: float, **extra: Any) -> dict[str, Any]:
    return {"t": now, "v": 0.0, "omega": 0.0, "status": status, **extra}


class _Latest:
    """The newest pose from the reader thread, or the reason reading ended."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.msg: PoseMessage | None = None
        self.fault: dict[str, Any] | None = None  # (status, reason) once reading stopped

    def read(self, stream: IO[str], clock: Callable[[], float]) -> None:
        for n, line in enumerate(stream, start=1):
            if not line.strip():
                continue
            try:
                msg = parse_line(line)
            except BadInput as err:
                with self.lock:
                    self.fault = stop(Status.BAD_INPUT, clock(), reason=f"line {n}: {err}")
                return
            with self.lock:
                self.msg = msg
        with self.lock:
            self.fault = stop(Status.END_OF_INPUT, clock(), reason="the input stream ended")


def run(driver: Driver, stdin: IO[str], stdout: IO[str], *,
        clock: Callable[[], float] = time.time, hz: float = CONTROL_HZ) -> int:
    """Command the robot at ``hz`` until it stops; returns the exit code (see :data:`FINAL`).

    A reader thread keeps the newest pose, so a tracker faster than 5 Hz is fine and a slow one
    shows up as stale input.
    """
    latest = _Latest()
    reader = threading.Thread(target=latest.read, args=(stdin, clock), daemon=True,
                              name="drive-reader")
    reader.start()
    period = 1.0 / hz if hz else DT
    next_tick = time.monotonic()
    while True:
        with latest.lock:
            msg, fault = latest.msg, latest.fault
        # a fault is acted on after the pose before it: a bad line stops at once
        line = fault if fault is not None and fault["status"] == Status.BAD_INPUT else (
            driver.command(msg, clock()))
        if line["status"] == Status.WAITING and fault is not None:
            line = fault
        elif line["status"] == Status.DRIVE and fault is not None:
            line = fault
        stdout.write(json.dumps(line) + "\n")
        stdout.flush()
        if line["status"] in FINAL:
            return FINAL[Status(line["status"])]
        next_tick += period
        time.sleep(max(0.0, next_tick - time.monotonic()))
