"""Tests for sim.layout: the shipped layouts and the validation of bad layout files."""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim.config import NavConfig
from sim.geometry import Boxes, disc_disc_distance
from sim.layout import LAYOUT_DIR, Layout, LayoutError, get_layout, layout_names, load_layout_file
from sim.robot import ROBOT_RADIUS

SHIPPED = ["corridor", "room"]
HUMAN_RADIUS = NavConfig().human_radius


def extents(layout: Layout) -> tuple[float, float]:
    x0, y0, x1, y1 = layout.bounds
    return x1 - x0, y1 - y0


# -- shipped layouts -------------------------------------------------------------------------


def test_shipped_layout_names():
    assert set(SHIPPED) <= set(layout_names())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_layout_loads(name):
    layout = get_layout(name)
    assert isinstance(layout, Layout)
    assert layout.name == name
    m = layout.n_obstacles
    assert m >= 1
    assert layout.box_center.shape == (m, 2)
    assert layout.box_half.shape == (m, 2)
    assert layout.box_yaw.shape == (m,)
    assert layout.box_height.shape == (m,)
    assert np.all(layout.box_half > 0)
    assert len(set(layout.obstacle_names)) == m
    assert set(layout.obstacle_kinds) <= {"wall", "furniture"}


def test_get_layout_is_cached():
    assert get_layout("room") is get_layout("room")


def test_corridor_size():
    ex, ey = extents(get_layout("corridor"))
    width, length = min(ex, ey), max(ex, ey)
    assert 1.8 <= width <= 2.6
    assert 7.0 <= length <= 9.0


def test_room_size_and_furniture():
    layout = get_layout("room")
    ex, ey = extents(layout)
    assert 4.5 <= ex <= 5.5
    assert 4.5 <= ey <= 5.5
    assert "furniture" in layout.obstacle_kinds


@pytest.mark.parametrize("name", SHIPPED)
def test_four_scenarios_numbered(name):
    layout = get_layout(name)
    assert len(layout.scenarios) == 4
    assert [s.id for s in layout.scenarios] == [0, 1, 2, 3]
    for i in range(4):
        assert layout.scenario(i).id == i
    assert layout.scenario(np.int64(2)).id == 2


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("index", range(4))
def test_scenario_poses_inside_and_collision_free(name, index):
    layout = get_layout(name)
    boxes = Boxes.from_layout(layout)
    s = layout.scenario(index)
    for what, xy, radius in (("human", s.human[:2], HUMAN_RADIUS),
                             ("robot_start", s.robot_start[:2], ROBOT_RADIUS),
                             ("goal", s.goal, ROBOT_RADIUS)):
        xy = np.asarray(xy, dtype=np.float64)
        assert layout.contains(xy), f"{what} outside the bounds"
        assert layout.contains(xy, margin=radius), f"{what} disc crosses the bounds"
        assert boxes.clearance(xy) >= radius, f"{what} disc touches an obstacle"
    for pose in (s.human, s.robot_start):
        assert -math.pi <= pose[2] <= math.pi
    gap = disc_disc_distance(np.array(s.robot_start), np.array(s.human))
    assert gap >= ROBOT_RADIUS + HUMAN_RADIUS


@pytest.mark.parametrize("name", SHIPPED)
def test_to_dict_round_trips_numbers(name):
    layout = get_layout(name)
    raw = json.loads((LAYOUT_DIR / f"{name}.json").read_text())
    d = layout.to_dict()
    assert json.loads(json.dumps(d)) == d  # plain JSON
    assert d["name"] == raw["name"]
    assert d["description"] == raw["description"]
    assert d["bounds"] == pytest.approx(raw["bounds"])
    assert len(d["obstacles"]) == len(raw["obstacles"])
    for got, want in zip(d["obstacles"], raw["obstacles"], strict=True):
        assert got["name"] == want["name"]
        assert got["kind"] == want["kind"]
        assert got["center"] == pytest.approx(want["center"], abs=1e-12)
        assert got["size"] == pytest.approx(want["size"], abs=1e-12)
        assert got["yaw"] == pytest.approx(want.get("yaw", 0.0), abs=1e-12)
        assert got["height"] == pytest.approx(want.get("height", 1.0), abs=1e-12)
    assert len(d["scenarios"]) == len(raw["scenarios"])
    for got, want in zip(d["scenarios"], raw["scenarios"], strict=True):
        assert got["id"] == want["id"]
        assert got["color"] == want["color"]
        assert got["label"] == want["label"]
        for key in ("human", "robot_start"):
            g = got[key]
            assert [g["x"], g["y"], g["yaw"]] == pytest.approx(want[key], abs=1e-12)
        assert [got["goal"]["x"], got["goal"]["y"]] == pytest.approx(want["goal"], abs=1e-12)


# -- bad names and indices -------------------------------------------------------------------


def test_unknown_layout_name_lists_available():
    with pytest.raises(LayoutError, match="unknown layout 'nowhere'") as err:
        get_layout("nowhere")
    msg = str(err.value)
    assert "available:" in msg
    for name in SHIPPED:
        assert name in msg


def test_scenario_index_too_large():
    with pytest.raises(LayoutError, match=r"has scenarios 0\.\.3; got 7"):
        get_layout("room").scenario(7)


def test_scenario_index_negative():
    with pytest.raises(LayoutError, match=r"has scenarios 0\.\.3; got -1"):
        get_layout("room").scenario(-1)


def test_scenario_index_bool():
    with pytest.raises(LayoutError, match=r"has scenarios 0\.\.3; got True"):
        get_layout("room").scenario(True)


# -- bad files -------------------------------------------------------------------------------


def room_data() -> dict:
    return copy.deepcopy(json.loads((LAYOUT_DIR / "room.json").read_text()))


def write(tmp_path: Path, data: object, fname: str = "room.json") -> Path:
    path = tmp_path / fname
    path.write_text(json.dumps(data))
    return path


def load_error(path: Path) -> str:
    with pytest.raises(LayoutError) as err:
        load_layout_file(path)
    msg = str(err.value)
    assert str(path) in msg  # every file error names the file
    return msg


def test_unmodified_copy_loads(tmp_path):
    layout = load_layout_file(write(tmp_path, room_data()))
    assert layout.name == "room"
    assert len(layout.scenarios) == 4


def test_missing_file(tmp_path):
    assert "does not exist" in load_error(tmp_path / "absent.json")


def test_invalid_json(tmp_path):
    path = tmp_path / "room.json"
    path.write_text('{"name": "room", "bounds": [0, 0, 5')
    assert "is not valid JSON" in load_error(path)


def test_top_level_not_object(tmp_path):
    assert "top level must be a JSON object" in load_error(write(tmp_path, [room_data()]))


def test_missing_field(tmp_path):
    data = room_data()
    del data["bounds"]
    assert "bounds: Field required" in load_error(write(tmp_path, data))


def test_extra_field(tmp_path):
    data = room_data()
    data["colour"] = "blue"
    assert "colour: Extra inputs are not permitted" in load_error(write(tmp_path, data))


def test_negative_box_size(tmp_path):
    data = room_data()
    data["obstacles"][4]["size"] = [-1.4, 0.8]
    msg = load_error(write(tmp_path, data))
    assert "obstacle 'table': size must be positive" in msg


def test_bounds_max_below_min(tmp_path):
    data = room_data()
    data["bounds"] = [5.0, 0.0, 0.0, 5.0]
    assert "max > min" in load_error(write(tmp_path, data))


def test_scenarios_not_numbered(tmp_path):
    data = room_data()
    data["scenarios"][2]["id"] = 5
    assert "scenarios must be numbered 0..3 in order" in load_error(write(tmp_path, data))


def test_scenario_human_outside_bounds(tmp_path):
    data = room_data()
    data["scenarios"][2]["human"] = [6.0, 3.4, 0.0]
    msg = load_error(write(tmp_path, data))
    assert "scenario 2: human [6.0, 3.4] lies outside the bounds" in msg


def test_duplicate_obstacle_names(tmp_path):
    data = room_data()
    data["obstacles"][4]["name"] = "wall_east"
    assert "obstacle names must be unique" in load_error(write(tmp_path, data))


def test_file_name_must_match_name(tmp_path):
    msg = load_error(write(tmp_path, room_data(), fname="lounge.json"))
    assert "name 'room' must match the file name" in msg
