"""Environment configuration: reward, termination and placement numbers in one dataclass."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace


@dataclass(frozen=True)
class NavConfig:
    """Numbers of the navigation task (seed paper, "Simulation" and "Training").

    Fields marked (decision) are not given by the paper; they are ours, and configurable.
    """

    max_steps: int = 300  # N_ep: steps (at 5 Hz) before a timeout
    collision_reward: float = -5.0  # reward on touching a wall, furniture or the human
    goal_reward: float = 5.0  # c_rew, paid on reaching the goal only if demo_goal_reward
    timeout_reward: float = -2.5  # reward when the goal is not reached within max_steps
    demo_goal_reward: bool = False  # True for demonstration transitions, False in training
    human_radius: float = 0.25  # (decision) m, disc of a standing adult's shoulders
    goal_radius: float = 0.20  # (decision) m, robot centre within this of the goal = success
    # (decision) share of training episodes in the random branch (robot, human, goal at
    # random; the rest around the anchors), docs/decisions/p-env-branch.md
    p_env: float = 0.25
    scenario_pos_noise: float = 0.15  # (decision) m, std of the jitter around a scenario's poses
    scenario_yaw_noise: float = 0.3  # (decision) rad, std of the yaw jitter around a scenario
    spawn_margin: float = 0.05  # (decision) m, free space kept around spawned humans and goals
    # (decision) m, free space around a spawned robot: room to turn away from a wall it faces
    # (at 0.10 m/s and 1 rad/s a Turtlebot needs ~0.1 m to turn 90 degrees)
    robot_spawn_clearance: float = 0.25
    min_start_human_gap: float = 0.3  # (decision) m, free gap between robot and human at start
    min_goal_distance: float = 1.0  # (decision) m, random goals are at least this far away
    # (decision) acceleration limits, off by default: the paper's executions ran in PyBullet
    # physics, navstudy's kinematics reach a commanded (v, omega) within one step. When set,
    # every controller alike (policies, planners, demo executions) is limited through
    # NavWorld.step; docs/decisions/simulator-dynamics.md says what this does and does not model.
    max_linear_accel: float | None = None  # m/s^2
    max_angular_accel: float | None = None  # rad/s^2

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not 0.0 <= self.p_env <= 1.0:
            raise ValueError(f"p_env must lie in [0, 1], got {self.p_env}")
        for name in ("human_radius", "goal_radius"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("max_linear_accel", "max_angular_accel"):
            value = getattr(self, name)
            if value is not None and not (0.0 < value < float("inf")):
                raise ValueError(f"{name} must be a positive finite number or None, got {value}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> NavConfig:
        """Build from a dict, rejecting unknown field names with a clear message."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown NavConfig field(s): {', '.join(unknown)}")
        return cls(**data)

    def with_(self, **changes: object) -> NavConfig:
        return replace(self, **changes)
