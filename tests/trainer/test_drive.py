"""``navstudy drive`` in closed loop, with ``sim`` standing in for the real robot.

The test is the tracking system: it writes the robot's pose (from a :class:`sim.world.NavWorld`
that executes each command for one 0.2 s step) and the person's as JSON lines, and reads the
commands back. The policy is tests/fixtures/room_policy (a real fast-preset room policy).
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim.layout import get_layout
from sim.placement import Placement
from sim.world import SUCCESS, NavWorld
from trainer.drive import BadInput, Driver, PoseMessage, Status, parse_line, run

REPO = Path(__file__).resolve().parents[2]
POLICY = REPO / "tests" / "fixtures" / "room_policy"
SCENARIO = 2
# A pose on the fixture policy's own way to scenario 2's goal (step 95 of its episode), so the
# closed loop lasts ~8 s at the real 5 Hz, not the ~27 s of the whole episode.
START = (3.037, 2.521, -0.061)


class Drive:
    """``navstudy drive`` as a subprocess, its output lines in a queue."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "drive", str(POLICY), "--layout", "room",
             *args], cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, bufsize=1)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(json.loads(line))
        self.lines.put(None)

    def send(self, text: str) -> None:
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def pose(self, robot, human, t: float | None = None) -> float:
        t = time.time() if t is None else t
        xyz = ("x", "y", "yaw")
        self.send(json.dumps({"t": t, "robot": dict(zip(xyz, map(float, robot), strict=True)),
                              "human": dict(zip(xyz, map(float, human), strict=True))}))
        return t

    def next(self, timeout: float = 60.0) -> dict | None:
        return self.lines.get(timeout=timeout)

    def until(self, pred, timeout: float = 60.0) -> dict:
        while True:
            line = self.next(timeout)
            assert line is not None, f"drive ended: {self.proc.stderr.read()}"
            if pred(line):
                return line

    def exit_code(self) -> int:
        self.proc.stdin.close()
        return self.proc.wait(timeout=30)


def test_drive_reaches_the_goal_of_a_room_scenario_in_closed_loop() -> None:
    layout = get_layout("room")
    sc = layout.scenario(SCENARIO)
    world = NavWorld(layout, 1)
    world.place(np.arange(1), Placement(np.array([START]), np.array([sc.human]),
                                        np.array([sc.goal])))
    human = np.asarray(sc.human, float)
    # staleness is not under test here (test_drive_stops_on_a_stale_line is): on a loaded
    # machine a pose of this loop once reached the drive 500 ms after it was stamped
    d = Drive("--scenario", str(SCENARIO), "--stale-ms", "30000")
    first = d.next()
    assert first["status"] == Status.WAITING and first["v"] == first["omega"] == 0.0
    steps, outcome = 0, None
    t = d.pose(world.robot[0], human)
    while True:
        line = d.until(lambda m, t=t: m.get("pose_t") == t or m["status"] != "drive")
        if line["status"] != Status.DRIVE:
            break
        assert 0.0 <= line["v"] <= 0.25 + 1e-6
        res = world.step(np.array([[line["v"], line["omega"]]]))
        outcome, steps = int(res.outcome[0]), steps + 1
        assert steps < 120, "no goal in 120 steps"
        t = d.pose(world.robot[0], human)
    assert line["status"] == Status.GOAL and line["v"] == line["omega"] == 0.0
    assert outcome == SUCCESS  # the world agrees: the robot is at the goal
    assert line["goal_distance"] <= 0.2 and steps > 20
    assert d.exit_code() == 0


class InProcess(Drive):
    """:func:`trainer.drive.run` (what the command runs) in a thread, on pipes: the same loop
    without a second interpreter's start-up."""

    def __init__(self, goal, stale_ms: float = 500.0) -> None:
        import io
        import os

        from trainer.export import load_torchscript_policy

        policy = load_torchscript_policy(POLICY / "policy.ts")
        policy(np.zeros((1, 14), np.float32))  # warm up, as the command does before it starts
        driver = Driver(policy, get_layout("room"), goal, stale_ms=stale_ms)
        r_in, w_in = os.pipe()
        r_out, w_out = os.pipe()
        self._stdin = io.TextIOWrapper(io.FileIO(w_in, "w"), line_buffering=True)
        out = io.TextIOWrapper(io.FileIO(w_out, "w"), line_buffering=True)
        self.code: int | None = None

        def body() -> None:
            self.code = run(driver, io.TextIOWrapper(io.FileIO(r_in, "r")), out)
            out.close()

        self.thread = threading.Thread(target=body, daemon=True)
        self.stdout = io.TextIOWrapper(io.FileIO(r_out, "r"))
        self.lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.thread.start()

    def _read(self) -> None:
        for line in self.stdout:
            self.lines.put(json.loads(line))
        self.lines.put(None)

    def send(self, text: str) -> None:
        self._stdin.write(text + "\n")

    def exit_code(self) -> int:
        self.thread.join(30)
        self._stdin.close()
        return self.code


def test_drive_stops_on_a_malformed_line() -> None:
    sc = get_layout("room").scenario(SCENARIO)
    d = InProcess(sc.goal)
    assert d.next()["status"] == Status.WAITING
    d.pose(START, sc.human)  # a good line, then at once a broken one
    d.send('{"t": 1, "robot": {"x": 1, "y": 2, "yaw": 0}, "human": ')
    line = d.until(lambda m: m["status"] != Status.DRIVE)
    assert line["status"] == Status.BAD_INPUT and line["v"] == line["omega"] == 0.0
    assert line["reason"].startswith("line 2: not JSON")
    assert d.next() is None and d.exit_code() == 2  # nothing after the stop


def test_drive_stops_on_a_stale_line() -> None:
    sc = get_layout("room").scenario(SCENARIO)
    d = InProcess(sc.goal, stale_ms=300)
    assert d.next()["status"] == Status.WAITING
    d.pose(START, sc.human)
    d.pose(START, sc.human, t=time.time() - 1.0)  # a pose that is already 1 s old
    line = d.until(lambda m: m["status"] != Status.DRIVE)
    assert line["status"] == Status.STALE and line["v"] == line["omega"] == 0.0
    assert "limit 300 ms" in line["reason"]
    assert d.next() is None and d.exit_code() == 3


def test_drive_stops_when_the_input_ends() -> None:
    sc = get_layout("room").scenario(SCENARIO)
    d = InProcess(sc.goal)
    assert d.next()["status"] == Status.WAITING
    d.pose(START, sc.human)
    d._stdin.close()
    line = d.until(lambda m: m["status"] != Status.DRIVE)
    assert line["status"] == Status.END_OF_INPUT and line["v"] == line["omega"] == 0.0
    assert d.next() is None


def test_bad_lines_name_what_is_wrong() -> None:
    ok = '{"t": 5, "robot": {"x": 1, "y": 2, "yaw": 0}, "human": {"x": 3, "y": 2, "yaw": 1}}'
    assert isinstance(parse_line(ok), PoseMessage)
    for text, why in [("[1, 2]", "expected a JSON object, got list"),
                      ('{"robot": {}}', "t: expected a finite timestamp"),
                      ('{"t": 1, "robot": {"x": 1, "y": 2, "yaw": 0}}', "human: expected an"),
                      ('{"t": 1, "robot": {"x": "1", "y": 2, "yaw": 0}, "human": {}}',
                       "robot.x: expected a finite number, got '1'"),
                      ('{"t": 1, "robot": {"x": NaN, "y": 2, "yaw": 0}, "human": {}}',
                       "robot.x: expected a finite number")]:
        with pytest.raises(BadInput, match=why):
            parse_line(text)


def test_the_observation_is_sims_own() -> None:
    """The driver's observation equals the world's for the same poses (one sensing)."""
    from trainer.export import load_torchscript_policy

    layout = get_layout("room")
    sc = layout.scenario(0)
    world = NavWorld(layout, 1)
    obs = world.place(np.arange(1), Placement(np.array([sc.robot_start]), np.array([sc.human]),
                                              np.array([sc.goal])))
    driver = Driver(load_torchscript_policy(POLICY / "policy.ts"), layout, sc.goal)
    mine, collided = driver.observe(PoseMessage(0.0, np.array(sc.robot_start),
                                                np.array(sc.human)))
    np.testing.assert_allclose(mine, obs.astype(np.float32))
    assert not collided
    line = driver.command(PoseMessage(10.0, np.array(sc.robot_start), np.array(sc.human)), 10.1)
    assert line["status"] == Status.DRIVE and line["v"] > 0
    assert driver.command(None, 0.0)["status"] == Status.WAITING


def test_cli_errors_are_clear(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from server.cli import main

    for args, why in [((str(POLICY), "--layout", "room"),
                       "exactly one of --scenario I and --goal X,Y"),
                      ((str(tmp_path), "--layout", "room", "--scenario", "0"),
                       "no exported policy (policy.ts)"),
                      ((str(POLICY), "--layout", "corridor", "--scenario", "0"),
                       "does not take layout 'corridor'"),
                      ((str(POLICY), "--layout", "room", "--goal", "1"), "--goal: expected X,Y")]:
        with pytest.raises(SystemExit) as exc:
            main(["drive", *args])
        assert exc.value.code == 2
        assert why in capsys.readouterr().err
