"""Demonstration processing: drawn stroke -> spline -> (v, omega) commands -> transitions.

Seed paper, "Collecting and Processing Demonstration Trajectories":

1. A smoothing 2-D spline through the drawn points over k in [0, 1] (k = normalised chord
   length), and a speed spline v(k) through the drawn speeds.
2. Command points along the spline, Delta d = v(k) Delta t apart at 5 Hz.
3. Per step, the differential-drive arc that joins consecutive command points: its heading
   change Delta alpha gives omega = Delta alpha / Delta t and its length Delta d gives
   v = Delta d / Delta t (so v / omega = Delta d / Delta alpha).
4. The robot starts at the stroke start facing along it; the goal is moved to the end of the
   executed trajectory; the commands are executed in the simulator and (s, a, r, s') recorded
   with the demonstration goal reward.
5. N_aug = 15 more executions start shifted along the spline by j * Delta d_0 / 16 (<= 5 cm).

A stroke that cannot be a demonstration raises :class:`DemoRejected` with a reason a
participant can read and a machine-readable ``code``; nothing is produced for it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator, splev, splprep

from demos.stroke import Stroke
from demos.transitions import Transitions
from sim.config import NavConfig
from sim.geometry import Boxes, arc_length, segment_lengths, wrap_angle
from sim.layout import Layout, LayoutError, get_layout
from sim.metrics import min_human_distance, path_length
from sim.placement import Placement
from sim.robot import DT, OMEGA_MAX, ROBOT_RADIUS, V_MAX, integrate
from sim.world import COLLISION, NavWorld

PROCESSING_VERSION = 1  # bump when processing changes what a stroke turns into
N_AUG = 15  # extra executions with the start shifted along the spline
SPEED_MIN, SPEED_MAX = 0.10, 0.25  # m/s, the speeds a participant may choose
MIN_LENGTH = 0.5  # m, shortest accepted stroke
MAX_POINTS = 20_000  # drawn points accepted in one stroke
MAX_START_OFFSET = 0.3  # m, first point to the scenario's robot start
SMOOTHING = 0.01  # (decision) m, rms jitter the 2-D smoothing spline may remove per point
END_WEIGHT = 50.0  # (decision) spline weight of the first/last drawn point: the ends stay put
DENSE_SPACING = 0.005  # (decision) m, spacing of the densely evaluated spline
_OMEGA_TOL = 1e-6  # rad/s slack before a turn counts as too sharp


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a stroke.

    Attributes:
        code: machine-readable reason (``too_short``, ``collision``, ...); tests assert these.
        reason: the sentence shown to the participant, in their words.
        where: the floor spot ``(x, y)`` the problem is at (marked in the scene), or None.
    """

    code: str
    reason: str
    where: tuple[float, float] | None = None


class DemoRejected(ValueError):
    """A stroke that cannot become a demonstration, with every problem found at once.

    Attributes:
        problems: what is wrong, in the order a participant would fix it.
        code: the first problem's code (``too_short``, ``collision``, ...).
        reason: all problems' sentences, joined.
    """

    def __init__(self, code: str | list[Problem], reason: str | None = None) -> None:
        problems = code if isinstance(code, list) else [Problem(code, reason or code)]
        self.problems = problems
        self.code = problems[0].code
        self.reason = " ".join(p.reason for p in problems)
        super().__init__(self.reason)

    @property
    def codes(self) -> list[str]:
        return [p.code for p in self.problems]

    def __reduce__(self) -> tuple:  # picklable across processes (the server's process pool)
        return (DemoRejected, (self.problems,))


@dataclass(frozen=True)
class DemoSummary:
    """What the experimenter and the participant see of a processed stroke."""

    length_m: float  # executed path length (first execution)
    duration_s: float
    mean_speed_mps: float
    min_human_distance_m: float  # centre to centre
    max_deviation_m: float  # executed poses vs the spline, over all executions
    n_executions: int
    n_transitions: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class ProcessedDemo:
    """A processed stroke: transitions of all executions plus the executed path."""

    stroke: Stroke
    transitions: Transitions
    execution: np.ndarray  # (T,) which execution (0 = unshifted) each transition belongs to
    path: np.ndarray  # (n + 1, 3) executed poses of execution 0
    speeds: np.ndarray  # (n,) executed speed per step of execution 0, m/s
    times: np.ndarray  # (n + 1,) seconds
    spline: np.ndarray  # (K, 2) the smoothed path, densely sampled
    spline_speed: np.ndarray  # (K,) the speed profile on it
    summary: DemoSummary
    goal: np.ndarray | None = None  # (2,) the goal of execution 0: the end of its commands
    processing_version: int = PROCESSING_VERSION


# -- checks ---------------------------------------------------------------------------------
# Rules the paper does not state, each a (decision), each shown to the participant with its
# reason: MIN_LENGTH (a stroke shorter than the robot's own few steps teaches nothing),
# MAX_START_OFFSET (the robot starts where the drawing starts, so a stroke begun far from the
# robot would teleport it), GOAL_TOLERANCE (below), the |omega| cap (the Kobuki cannot turn
# faster, so such a path cannot be driven as drawn) and the 300-step limit (an episode ends
# there in training, so a longer demonstration would never reach its goal).
GOAL_TOLERANCE = 0.4  # (decision) m, last drawn point to the green cone's centre: the robot's
# diameter (0.35 m) plus 5 cm, so a stroke that ends touching the cone on any side is accepted


# metres from the origin beyond which a point is on no floor navstudy simulates
FAR_OFF_FLOOR = 1e3


def _check_points(pts: np.ndarray, layout: Layout, start: tuple[float, float, float],
                  goal: tuple[float, float] | None = None) -> list[Problem]:
    """The cheap checks on the raw points, in the order a participant would fix them.

    A stroke that cannot be read at all (too few or many points, NaN) raises at once; every
    other problem is collected, so the participant hears of all of them together.
    """
    n = len(pts)
    if n < 2:
        raise DemoRejected("too_few_points", "Draw a path: a stroke needs at least 2 points.")
    if n > MAX_POINTS:
        raise DemoRejected("too_many_points", f"The stroke has {n} points; at most "
                           f"{MAX_POINTS} are accepted. Draw it again in one go.")
    if not np.all(np.isfinite(pts)):
        raise DemoRejected("not_finite", "The stroke contains invalid numbers (NaN or "
                           "infinity); draw it again.")
    problems: list[Problem] = []
    bad = np.flatnonzero((pts[:, 2] < SPEED_MIN - 1e-9) | (pts[:, 2] > SPEED_MAX + 1e-9))
    if len(bad):
        i = bad[0]
        problems.append(Problem(
            "speed_out_of_range", f"Speed {pts[i, 2]:.2f} m/s at point {i} is outside the "
            f"allowed {SPEED_MIN:.2f}-{SPEED_MAX:.2f} m/s.", _xy(pts[i])))
    out = np.flatnonzero(~layout.contains(pts[:, :2]))
    if len(out):
        i = out[0]
        problems.append(Problem("outside_layout", f"Part of the path lies outside the "
                                f"{layout.name}.", _xy(pts[i])))
    length = float(segment_lengths(pts).sum())
    if length < MIN_LENGTH:
        problems.append(Problem("too_short", f"The path is only {length:.2f} m long; draw at "
                                f"least {MIN_LENGTH:.1f} m.", _xy(pts[-1])))
    offset = float(np.hypot(pts[0, 0] - start[0], pts[0, 1] - start[1]))
    if offset > MAX_START_OFFSET:
        problems.append(Problem(
            "start_too_far", f"Start the path at the robot: its first point is {offset:.2f} m "
            f"away from it (at most {MAX_START_OFFSET:.1f} m).", _xy(pts[0])))
    if goal is not None:
        miss = float(np.hypot(pts[-1, 0] - goal[0], pts[-1, 1] - goal[1]))
        if miss > GOAL_TOLERANCE:
            problems.append(Problem(
                "end_far_from_goal", f"End the path at the green cone: it stops {miss:.1f} m "
                f"short of it (at most {GOAL_TOLERANCE:.1f} m).", _xy(pts[-1])))
    return problems


def _xy(p: np.ndarray) -> tuple[float, float]:
    return round(float(p[0]), 3), round(float(p[1]), 3)


def _collision_problem(layout: Layout, config: NavConfig, obs: np.ndarray,
                       pose: np.ndarray) -> Problem:
    if obs[0] < ROBOT_RADIUS + config.human_radius:
        what = "come too close to the person: it would touch the human"
    elif not layout.contains(pose[:2]):
        what = "leave the floor"
    else:
        i = int(np.argmin(obs[4::2]))
        kind, name = layout.obstacle_kinds[i], layout.obstacle_names[i]
        what = "run into a wall" if kind == "wall" else f"run into the {name}"
    return Problem("collision", f"The robot would {what}. Keep the path at least "
                   f"{ROBOT_RADIUS:.2f} m (the robot's radius) away from it.", _xy(pose))


def _check_commanded_path(layout: Layout, config: NavConfig, pts: np.ndarray,
                          human: tuple[float, float, float]) -> list[Problem]:
    """Problems where the command points touch anything, up to the path's very end: the first
    spot for each thing touched (the human, the floor's edge, each wall or piece of furniture).

    The execution stops once the robot is within the goal radius of the end, so the last
    ~20 cm are checked here, geometrically, with the same geometry the simulator uses.
    """
    d_obs, _, _ = Boxes.from_layout(layout).nearest(pts)
    d_h = np.hypot(pts[:, 0] - human[0], pts[:, 1] - human[1])
    kinds = {
        "human": d_h < ROBOT_RADIUS + config.human_radius,
        "floor": ~layout.contains(pts),
        **{f"obstacle{j}": d_obs[:, j] < ROBOT_RADIUS for j in range(layout.n_obstacles)},
    }
    problems = []
    for bad in kinds.values():
        if bad.any():
            i = int(np.argmax(bad))
            obs = np.full(4 + 2 * layout.n_obstacles, np.inf)
            obs[0], obs[4::2] = d_h[i], d_obs[i]
            problems.append((i, _collision_problem(layout, config, obs, pts[i])))
    return [p for _, p in sorted(problems, key=lambda ip: ip[0])]


# -- the spline -----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Spline:
    s: np.ndarray  # (K,) arc length
    xy: np.ndarray  # (K, 2)
    heading: np.ndarray  # (K,) unwrapped tangent direction
    v: np.ndarray  # (K,) speed profile
    t: np.ndarray  # (K,) time to reach s when following v


def _fit_spline(pts: np.ndarray) -> _Spline:
    # Thin out points closer than 0.1 mm along the stroke (a mouse at rest, or a stroke drawn
    # with very many points): the spline parameter must increase strictly. Measured along the
    # cumulative length, so a long run of tiny steps still keeps one point per 0.1 mm.
    chord = arc_length(pts)
    _, first = np.unique(np.floor(chord / 1e-4), return_index=True)
    keep = np.union1d(first, [len(pts) - 1])
    pts, chord = pts[keep], chord[keep]
    if chord[-1] - chord[-2] < 1e-4:  # the forced last point may sit on its predecessor
        pts, chord = np.delete(pts, -2, axis=0), np.delete(chord, -2)
    k = chord / chord[-1]
    m = len(pts)
    degree = min(3, m - 1)
    smoothing = m * SMOOTHING**2 if m > degree + 1 else 0.0
    weights = np.ones(m)
    weights[[0, -1]] = END_WEIGHT  # the robot starts where the participant started drawing
    tck, _ = splprep([pts[:, 0], pts[:, 1]], u=k, w=weights, k=degree, s=smoothing)
    # Evaluate densely, then re-measure arc length on the dense polyline.
    n_dense = int(np.clip(chord[-1] / DENSE_SPACING, 200, 20_000))
    kk = np.linspace(0.0, 1.0, n_dense)
    x, y = splev(kk, tck)
    dx, dy = splev(kk, tck, der=1)
    xy = np.column_stack([x, y])
    s = arc_length(xy)
    # Speed spline over the same k: monotone cubic (PCHIP), so a speed change drawn with the
    # hotkeys does not overshoot outside the allowed range.
    speed = PchipInterpolator(k, pts[:, 2])(kk) if m > 2 else np.interp(kk, k, pts[:, 2])
    v = np.clip(speed, SPEED_MIN, SPEED_MAX)
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1 / v[1:] + 1 / v[:-1]))])
    return _Spline(s, xy, np.unwrap(np.arctan2(dy, dx)), v, t)


def _commands(sp: _Spline, shifts: np.ndarray) -> tuple[np.ndarray, ...]:
    """Command points and (v, omega) for executions starting ``shifts`` metres along.

    Command points are where the speed profile puts the robot at t = 0, dt, 2 dt, ... (the
    continuous form of Delta d = v(k) Delta t: each step covers the profile's mean speed over
    the step). The path ends at the last whole step (at most one step, <= 5 cm, before the
    spline's end).

    Returns: ``points (E, n+1, 2)``, ``start heading (E,)``, ``v (E, n)``, ``omega (E, n)``,
    ``n_steps (E,)``, ``s (E, n+1)`` arc length of each point; entries past an execution's
    ``n_steps`` are NaN (``s`` is clamped to the end).
    """
    t0 = np.interp(shifts, sp.s, sp.t)
    n_steps = np.floor((sp.t[-1] - t0) / DT + 1e-9).astype(int)
    n = int(n_steps.max())
    times = t0[:, None] + DT * np.arange(n + 1)
    valid = np.arange(n + 1)[None, :] <= n_steps[:, None]
    s = np.interp(np.where(valid, times, sp.t[-1]), sp.t, sp.s)
    pts = np.stack([np.interp(s, sp.s, sp.xy[:, 0]), np.interp(s, sp.s, sp.xy[:, 1])], axis=-1)
    theta0 = np.interp(shifts, sp.s, sp.heading)
    chord = np.diff(pts, axis=1)
    length = np.hypot(chord[..., 0], chord[..., 1])
    phi = np.unwrap(np.arctan2(chord[..., 1], chord[..., 0]), axis=1)
    phi = phi + 2 * np.pi * np.round((theta0[:, None] - phi[:, :1]) / (2 * np.pi))
    # The exact arc from a pose with heading theta_i to the next point has its chord at
    # theta_i + Delta alpha / 2, so theta_{i+1} = 2 phi_i - theta_i; unrolled as an
    # alternating sum, vectorised over steps.
    sign = (-1.0) ** np.arange(n)
    theta = sign * (theta0[:, None] + np.concatenate(
        [np.zeros((len(shifts), 1)), np.cumsum(-2.0 * sign * phi, axis=1)[:, :-1]], axis=1))
    half = wrap_angle(phi - theta)  # Delta alpha / 2 per step
    v = length / (DT * np.sinc(half / np.pi))  # arc length / dt
    omega = 2.0 * half / DT
    step_valid = valid[:, 1:]
    v[~step_valid] = np.nan
    omega[~step_valid] = np.nan
    pts[~valid] = np.nan
    return pts, theta0, v, omega, n_steps, s


def _max_deviation(sp: _Spline, poses: np.ndarray, actions: np.ndarray, s_cmd: np.ndarray,
                   alive: np.ndarray) -> float:
    """Largest distance of the executed path from the spline, over all executions.

    Each executed pose, and the midpoint of each executed arc (where a heading error would show
    most), is compared with the spline point at the same arc length: an upper bound on its
    distance to the curve, and tight here because the executed arcs follow the spline's length.
    """
    n = alive.shape[0]
    ok = alive.T  # (E, n)
    start = poses[:n].transpose(1, 0, 2)  # (E, n, 3) pose before each step
    mid = integrate(start, actions[:, :n, 0], actions[:, :n, 1], DT / 2)[..., :2][ok]
    end = poses[1:n + 1].transpose(1, 0, 2)[..., :2][ok]
    s_mid = (0.5 * (s_cmd[:, :n] + s_cmd[:, 1:n + 1]))[ok]
    s_end = s_cmd[:, 1:n + 1][ok]
    pts = np.concatenate([mid, end])
    s_at = np.concatenate([s_mid, s_end])
    ref = np.column_stack([np.interp(s_at, sp.s, sp.xy[:, 0]), np.interp(s_at, sp.s, sp.xy[:, 1])])
    d = np.hypot(*(pts - ref).T)
    return float(d.max()) if len(d) else 0.0


# -- processing -----------------------------------------------------------------------------
def process_stroke(stroke: Stroke, *, config: NavConfig | None = None,
                   backend: str = "numpy", require_goal: bool = False) -> ProcessedDemo:
    """Turn a stroke into demonstration transitions, or raise :class:`DemoRejected` with
    every problem found.

    Args:
        stroke: the drawn path.
        config: task numbers (the demonstration goal reward is switched on here).
        backend: sim backend that executes the commands (``numpy`` or ``bullet``).
        require_goal: also require the stroke to end within :data:`GOAL_TOLERANCE` of the
            scenario's goal (the participant scene does; stored strokes and hand-built test
            strokes may end short of it, and the goal moves to their end).
    """
    try:
        layout = get_layout(stroke.layout)
        scenario = layout.scenario(stroke.scenario)
    except LayoutError as err:
        raise DemoRejected("unknown_scenario", str(err)) from None
    config = (config or NavConfig()).with_(demo_goal_reward=True)
    pts = stroke.array()
    problems = _check_points(pts, layout, scenario.robot_start,
                             scenario.goal if require_goal else None)
    if any(p.code == "too_short" for p in problems):
        raise DemoRejected(problems)
    if np.abs(pts[:, :2]).max() > FAR_OFF_FLOOR:
        # (decision) points kilometres from any floor are a client's numbers, not a drawing:
        # they are reported as outside the layout, and the path's own checks, whose spline fit
        # fails or overflows on such numbers, are not attempted
        raise DemoRejected(problems or [Problem(
            "outside_layout", f"Part of the path lies outside the {layout.name}.")])
    # The path's own problems are looked for even when the raw points have some (with the
    # speeds clipped), so the participant hears of all of them at once.
    sp = _fit_spline(np.column_stack([pts[:, :2], np.clip(pts[:, 2], SPEED_MIN, SPEED_MAX)]))

    shifts = np.arange(N_AUG + 1) * (sp.v[0] * DT / (N_AUG + 1))
    cmd_pts, theta0, v, omega, n_steps, s_cmd = _commands(sp, shifts)
    if n_steps.min() < 1:
        raise DemoRejected(problems + [Problem(
            "too_short", "The path is too short for the robot to drive it; draw at least "
            f"{MIN_LENGTH:.1f} m.", _xy(pts[-1]))])
    too_sharp = np.nanmax(np.abs(omega), axis=0) > OMEGA_MAX + _OMEGA_TOL
    if too_sharp.any():
        i = int(np.argmax(too_sharp))
        problems.append(Problem(
            "too_sharp", f"A corner is too sharp for the robot: the path turns too sharply "
            f"there (the robot turns at most {OMEGA_MAX:.0f} rad/s); draw a wider curve or "
            "slow down there.", _xy(cmd_pts[0, min(i, n_steps[0]), :])))
    problems += _check_commanded_path(layout, config, cmd_pts[0, : n_steps[0] + 1],
                                      scenario.human)
    if n_steps.max() > config.max_steps:
        problems.append(Problem(
            "too_long", f"Following this path takes {n_steps.max() * DT:.0f} s; the robot must "
            f"reach its goal within {config.max_steps * DT:.0f} s. Draw it shorter or faster.",
            None))
    if problems:
        raise DemoRejected(problems)
    return _execute(stroke, layout, scenario.human, config, backend, sp, cmd_pts, theta0, v,
                    omega, n_steps, s_cmd)


def _execute(stroke: Stroke, layout: Layout, human: tuple[float, float, float],
             config: NavConfig, backend: str, sp: _Spline, cmd_pts: np.ndarray,
             theta0: np.ndarray, v: np.ndarray, omega: np.ndarray,
             n_steps: np.ndarray, s_cmd: np.ndarray) -> ProcessedDemo:
    """Run every execution in one batched world and record its transitions."""
    e = len(theta0)
    world = NavWorld(layout, e, config=config, backend=backend)
    try:
        ends = cmd_pts[np.arange(e), n_steps]  # the goal moves to each trajectory's end
        obs = world.place(np.arange(e), Placement(
            np.column_stack([cmd_pts[:, 0], theta0]), np.tile(human, (e, 1)), ends)).copy()
        n = int(n_steps.max())
        actions = np.nan_to_num(np.stack([np.minimum(v, V_MAX), omega], axis=-1))
        rec_obs = np.empty((n, e, world.obs_dim))
        rec_next = np.empty((n, e, world.obs_dim))
        rec_r = np.empty((n, e))
        rec_term = np.zeros((n, e), bool)
        poses = np.zeros((n + 1, e, 3))  # rows past an early end stay finite
        poses[0] = world.robot
        active = np.ones(e, bool)
        alive = np.zeros((n, e), bool)
        for i in range(n):
            res = world.step(actions[:, i])
            rec_obs[i], rec_next[i], rec_r[i], rec_term[i] = obs, res.obs, res.reward, \
                res.terminated
            poses[i + 1] = world.robot
            alive[i] = active & (i < n_steps)
            hit = alive[i] & (res.outcome == COLLISION)
            if hit.any():
                k = int(np.argmax(hit))
                raise DemoRejected([_collision_problem(layout, config, res.obs[k],
                                                       world.robot[k])])
            active &= ~res.terminated & (i + 1 < n_steps)
            obs = res.obs
            if not active.any():
                break
    finally:
        world.close()

    steps_per_exec = alive.sum(axis=0)
    dev = _max_deviation(sp, poses, actions, s_cmd, alive)
    # Recorded time-major (step, execution); stored execution-major, execution 0 first.
    alive_em = alive.T
    transitions = Transitions(
        rec_obs.transpose(1, 0, 2)[alive_em].astype(np.float32),
        actions[:, :n][alive_em].astype(np.float32),
        rec_r.T[alive_em].astype(np.float32),
        rec_next.transpose(1, 0, 2)[alive_em].astype(np.float32),
        rec_term.T[alive_em])
    execution = np.repeat(np.arange(e), steps_per_exec)
    m0 = int(steps_per_exec[0])
    path = poses[:m0 + 1, 0]
    speeds = segment_lengths(path) / DT
    length = path_length(path[:, :2])
    summary = DemoSummary(
        length_m=length, duration_s=m0 * DT, mean_speed_mps=length / (m0 * DT),
        min_human_distance_m=min_human_distance(path[:, :2], np.asarray(human[:2])),
        max_deviation_m=dev, n_executions=e, n_transitions=transitions.size)
    return ProcessedDemo(stroke, transitions, execution, path, speeds, DT * np.arange(m0 + 1),
                         sp.xy, sp.v, summary, goal=ends[0].copy())
