"""The stage: the layout as per-client scene nodes (floor, walls, furniture, the human, the
robot, the goal).

Everything is added to ``client.scene`` (not the shared scene), so a visitor with an unknown
token sees no layout at all and each participant sees only their own scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
import viser
import viser.transforms as tf

from server.scene.scene_math import hex_rgb
from sim.config import NavConfig
from sim.layout import Layout, Scenario
from sim.robot import ROBOT_HEIGHT, ROBOT_RADIUS

FLOOR_THICKNESS = 0.02  # m; the floor's top face is z = 0
GOAL_COLOR = (40, 180, 60)
WALL_COLOR = (150, 150, 160)
FURNITURE_COLOR = (150, 110, 70)
# (decision) In the overview, a wall between the camera and the floor is drawn see-through:
# 1 m high, it hid the strip of floor behind it (about 0.6 m in the corridor at 1280x800), where
# paths along that wall run. Other views and walls stay solid.
SEE_THROUGH = 0.15  # opacity of such a wall


@dataclass
class Stage:
    """Handles of one client's layout scene."""

    layout: Layout
    scenario: Scenario
    floor: viser.BoxHandle
    robot: viser.FrameHandle
    nodes: list = field(default_factory=list)
    client: viser.ClientHandle | None = None
    root: str = "/world"
    clear_walls: frozenset[int] = frozenset()  # obstacles drawn see-through now

    def see_through(self, camera: tuple[float, float, float] | None) -> None:
        """Draw the walls between ``camera`` and the floor see-through (None: all solid)."""
        want = frozenset() if camera is None else frozenset(_walls_in_front(self.layout, camera))
        if want == self.clear_walls or self.client is None:
            return
        for i in want ^ self.clear_walls:
            handle = _obstacle(self.client.scene, self.layout, i, self.root,
                               SEE_THROUGH if i in want else None)
            self.nodes = [n for n in self.nodes if n.name != handle.name] + [handle]
        self.clear_walls = want

    def reset_robot(self) -> None:
        """Put the robot back on its start pose."""
        x, y, yaw = self.scenario.robot_start
        self.robot.position = (x, y, 0.0)
        self.robot.wxyz = tf.SO3.from_z_radians(yaw).wxyz

    def remove(self) -> None:
        for node in reversed(self.nodes):
            node.remove()
        self.nodes.clear()


PROBLEMS = "/problems"
PROBLEM_COLOR = (220, 30, 30)


def mark_problems(client: viser.ClientHandle, spots: list[tuple[float, float] | None]) -> None:
    """Mark each problem's floor spot with a numbered red ring (none: remove the marks)."""
    client.scene.remove_by_name(PROBLEMS)
    for i, where in enumerate(spots, start=1):
        if where is None:
            continue
        ring = trimesh.creation.annulus(r_min=0.16, r_max=0.24, height=0.02, sections=32)
        client.scene.add_mesh_simple(f"{PROBLEMS}/{i}", ring.vertices, ring.faces,
                                     color=PROBLEM_COLOR, position=(where[0], where[1], 0.02),
                                     cast_shadow=False)
        client.scene.add_label(f"{PROBLEMS}/{i}/label", str(i), position=(0.0, 0.0, 0.35))


FOV_HALF_ANGLE = math.radians(60.0)  # (decision) the wedge: where a person notices a robot
FOV_RADIUS = 1.2  # m, the wedge's reach on the floor (a cue, not a sensor)


def _fov_wedge(half_angle: float, radius: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A flat fan on the floor, apex at the origin, opening along +x."""
    a = np.linspace(-half_angle, half_angle, n)
    verts = np.vstack([[0.0, 0.0, 0.0], np.column_stack(
        [radius * np.cos(a), radius * np.sin(a), np.zeros(n)])])
    faces = np.column_stack([np.zeros(n - 1), np.arange(1, n), np.arange(2, n + 1)])
    return verts, faces.astype(np.int32)


def _human(s, root: str, scenario: Scenario) -> list:
    """A standing person whose front shows at a glance from any view: shoulders wider than
    deep, feet pointing forward, a face (eyes, nose), and a field-of-view wedge on the floor.
    The torso's half-width is the collision disc's radius (NavConfig.human_radius)."""
    hx, hy, hyaw = scenario.human
    rgb = hex_rgb(scenario.color)
    skin, dark = (240, 205, 170), (40, 40, 50)
    r = NavConfig().human_radius
    h = f"{root}/human"
    nodes = [s.add_frame(h, show_axes=False, position=(hx, hy, 0.0),
                         wxyz=tf.SO3.from_z_radians(hyaw).wxyz)]
    add = nodes.append
    add(s.add_box(f"{h}/torso", color=rgb, dimensions=(0.24, 2 * r, 0.62),
                  position=(0.0, 0.0, 1.08)))
    for side, y in (("left", 0.1), ("right", -0.1)):
        add(s.add_cylinder(f"{h}/leg_{side}", radius=0.07, height=0.78, color=dark,
                           position=(0.0, y, 0.39)))
        add(s.add_box(f"{h}/foot_{side}", color=dark, dimensions=(0.26, 0.1, 0.06),
                      position=(0.08, y, 0.03)))  # toes forward
    add(s.add_icosphere(f"{h}/head", radius=0.11, color=skin, position=(0.0, 0.0, 1.52)))
    for side, y in (("left", 0.04), ("right", -0.04)):
        add(s.add_icosphere(f"{h}/eye_{side}", radius=0.018, color=dark,
                            position=(0.1, y, 1.55)))
    add(s.add_box(f"{h}/nose", color=skin, dimensions=(0.06, 0.03, 0.04),
                  position=(0.12, 0.0, 1.5)))
    verts, faces = _fov_wedge(FOV_HALF_ANGLE, FOV_RADIUS)
    add(s.add_mesh_simple(f"{h}/view", verts, faces, color=rgb, opacity=0.25, side="double",
                          position=(0.0, 0.0, 0.004), cast_shadow=False,
                          receive_shadow=False))
    arrow = _cone(0.1, 0.3)
    add(s.add_mesh_simple(f"{h}/arrow", arrow.vertices, arrow.faces, color=rgb,
                          position=(FOV_RADIUS + 0.05, 0.0, 0.03),
                          wxyz=tf.SO3.from_y_radians(math.pi / 2).wxyz))
    return nodes


def _cone(radius: float, height: float) -> trimesh.Trimesh:
    # viser has no add_cone; trimesh's cone has its base at z = 0 and its tip at +z.
    return trimesh.creation.cone(radius=radius, height=height, sections=24)


def build_stage(client: viser.ClientHandle, layout: Layout, scenario: Scenario,
                root: str = "/world") -> Stage:
    """Add the layout and the scenario's human, robot and goal to ``client``'s scene."""
    s = client.scene
    nodes: list = []
    x0, y0, x1, y1 = layout.bounds
    # The scene server turns the environment map off (too slow for software WebGL); without
    # it, faces away from the default lights would be black.
    nodes.append(s.add_light_ambient(f"{root}/ambient", intensity=1.0))
    # A thin box, not a grid: only meshes receive the pointer events drawing relies on.
    floor = s.add_box(f"{root}/floor", color=(232, 232, 226),
                      dimensions=(x1 - x0, y1 - y0, FLOOR_THICKNESS),
                      position=((x0 + x1) / 2, (y0 + y1) / 2, -FLOOR_THICKNESS / 2),
                      cast_shadow=False)
    nodes.append(floor)
    nodes.append(s.add_grid(f"{root}/grid", width=x1 - x0, height=y1 - y0, cell_size=0.5,
                            section_size=1.0, position=((x0 + x1) / 2, (y0 + y1) / 2, 0.001),
                            shadow_opacity=0.0))
    for i in range(layout.n_obstacles):
        nodes.append(_obstacle(s, layout, i, root, None))

    nodes += _human(s, root, scenario)

    # The robot: a dark disc with a white front marker; the frame is what replays move.
    rx, ry, ryaw = scenario.robot_start
    robot = s.add_frame(f"{root}/robot", show_axes=False, position=(rx, ry, 0.0),
                        wxyz=tf.SO3.from_z_radians(ryaw).wxyz)
    nodes.append(robot)
    nodes.append(s.add_cylinder(f"{root}/robot/base", radius=ROBOT_RADIUS, height=ROBOT_HEIGHT,
                                color=(60, 60, 70), position=(0.0, 0.0, ROBOT_HEIGHT / 2)))
    nodes.append(s.add_box(f"{root}/robot/front", color=(250, 250, 250),
                           dimensions=(0.07, 0.12, 0.02),
                           position=(ROBOT_RADIUS - 0.05, 0.0, ROBOT_HEIGHT + 0.01)))

    gx, gy = scenario.goal
    goal = _cone(0.15, 0.4)
    nodes.append(s.add_mesh_simple(f"{root}/goal", goal.vertices, goal.faces, color=GOAL_COLOR,
                                   position=(gx, gy, 0.0), cast_shadow=False))
    return Stage(layout, scenario, floor, robot, nodes, client, root)


def _obstacle(s, layout: Layout, i: int, root: str, opacity: float | None) -> viser.BoxHandle:
    """Obstacle ``i`` as a box (added again under the same name, it replaces the old one)."""
    cx, cy = layout.box_center[i]
    sx, sy = 2 * layout.box_half[i]
    height = float(layout.box_height[i])
    color = WALL_COLOR if layout.obstacle_kinds[i] == "wall" else FURNITURE_COLOR
    return s.add_box(f"{root}/obstacles/{layout.obstacle_names[i]}", color=color,
                     dimensions=(sx, sy, height), position=(cx, cy, height / 2),
                     wxyz=tf.SO3.from_z_radians(float(layout.box_yaw[i])).wxyz,
                     opacity=opacity)


def _walls_in_front(layout: Layout, camera: tuple[float, float, float]) -> list[int]:
    """The walls beyond the floor's edge on the camera's side (seen from above the floor)."""
    x0, y0, x1, y1 = layout.bounds
    out = []
    for i in range(layout.n_obstacles):
        if layout.obstacle_kinds[i] != "wall":
            continue
        c = np.asarray(layout.box_center[i], np.float64)
        beyond_x = (c[0] < x0 and camera[0] < x0) or (c[0] > x1 and camera[0] > x1)
        beyond_y = (c[1] < y0 and camera[1] < y0) or (c[1] > y1 and camera[1] > y1)
        if beyond_x or beyond_y:
            out.append(i)
    return out
