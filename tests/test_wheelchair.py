"""The real wheelchair (issue 26): the chair's body and occupant, its heading, a slab table
with a floor, and the target's size limit; real PyBullet, real OMPL."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ers.errors import SceneError
from ers.exact import PlannerConfig, cell_paths, start_configuration
from ers.exact.bound import bound_context, empty_scene, scene_bound_key
from ers.exact.planning import segment_points
from ers.robot import arm
from ers.robot.world import get_world
from ers.scene import Grid, parse_scene
from ers.scene.masks import chair_blocked, zero_cells
from ers.scene.model import EXAMPLE_SCENE


def _scene(**extra: object) -> dict[str, object]:
    d: dict[str, object] = json.loads(json.dumps(EXAMPLE_SCENE))
    d.update(extra)
    return d


KITCHEN_TABLE = {"center": [0.0, 0.45], "size": [2.0, 1.0], "thickness_m": 0.04, "height_m": 0.72}


def test_a_scene_without_the_new_fields_keeps_its_json_and_digest() -> None:
    plain = parse_scene(_scene())
    assert "wheelchair" not in plain.canonical_json()
    assert "thickness_m" not in plain.canonical_json()
    assert plain.endless_support() and plain.floor_z() is None
    assert bound_context(plain) is None


def test_the_default_wheelchair_comes_from_the_profile_and_round_trips() -> None:
    scene = parse_scene(_scene(wheelchair={}))
    chair = scene.wheelchair
    assert chair is not None and chair.side == "right" and chair.heading == "face_target"
    assert len(chair.body) == 7 and len(chair.occupant) == 7
    again = parse_scene(json.loads(scene.canonical_json()))
    assert again.digest() == scene.digest()
    # the occupant sits to the chair's left of a right-side mount, grown by the margin
    boxes = {name: (c, s) for name, c, s in chair.collision_boxes()}
    c, s = boxes["occupant:torso"]
    assert c[1] > 0.2 and np.allclose(s, np.array(chair.occupant[1].size) + 0.1)
    left = parse_scene(_scene(wheelchair={"side": "left"})).wheelchair
    assert left is not None
    assert left.collision_boxes()[1][1][1] == -boxes["body:seat"][0][1]


@pytest.mark.parametrize(
    ("extra", "field", "words"),
    [
        ({"wheelchair": {"heading": []}}, "wheelchair.heading", "at least 1"),
        ({"wheelchair": {"heading": [math.nan]}}, "wheelchair.heading.list.0", "finite"),
        ({"wheelchair": {"heading": "north"}}, "wheelchair.heading", "face_target"),
        ({"wheelchair": {"occupant_margin_m": -0.01}}, "wheelchair.occupant_margin_m", "0"),
        (
            {"wheelchair": {"occupant": [{"center": [0.03, 0.0, 0.2], "size": [0.1, 0.1, 0.1]}]}},
            "wheelchair",
            "overlaps the arm's mount",
        ),
        (
            {"wheelchair": {"body": [{"center": [0.0, 0.0, 0.1], "size": [0.05, 0.05, 0.05]}]}},
            "wheelchair",
            "overlaps the arm's mount",
        ),
        ({"target": {"radius": 0.1, "height": 0.2}}, "target.radius", "wider than the hand"),
        (
            {"table": {"center": [0, 0.45], "size": [2, 1], "height_m": 0.72}},
            "table",
            "needs thickness_m",
        ),
        ({"table": KITCHEN_TABLE, "wheelchair": {}}, "(scene)", "set base_z"),
    ],
)
def test_bad_wheelchair_input_is_refused_naming_the_field(
    extra: dict[str, object], field: str, words: str
) -> None:
    with pytest.raises(SceneError) as err:
        parse_scene(_scene(**extra))
    text = str(err.value)
    assert field in text and words in text, text


def test_the_chair_fits_only_where_its_footprint_clears_the_table_and_target() -> None:
    scene = parse_scene(_scene(wheelchair={}))
    pts = scene.grid.points()
    blocked = chair_blocked(scene, pts)[0]
    plain = zero_cells(parse_scene(_scene()), pts)
    # the chair is bigger than the 5 cm base: more cells are out, never fewer
    assert (zero_cells(scene, pts) >= plain).all() and blocked.sum() > plain.sum()
    # a cell just in front of the table's edge is blocked facing the table (the footrest
    # reaches 0.42 m ahead) and free side-on, where the chair's flank is 0.06 m from the mount
    cell = np.array([[0.0, -0.45]])
    side = parse_scene(_scene(wheelchair={"heading": "side_on"}))
    assert chair_blocked(scene, cell)[0, 0] and not chair_blocked(side, cell)[0, 0]
    many = parse_scene(_scene(wheelchair={"heading": [0.0, math.pi / 2, math.pi]}))
    assert chair_blocked(many, pts).shape == (3, 20, 20)
    # a floor-standing obstacle blocks the footprint; the same box on the table does not
    on_floor = parse_scene(
        _scene(
            table=KITCHEN_TABLE,
            base_z=0.52 - 0.72,
            wheelchair={"heading": [math.pi / 2]},
            obstacles=[{"center": [0.6, -0.3, -0.5], "size": [0.2, 0.2, 0.4]}],
        )
    )
    assert chair_blocked(on_floor, np.array([[0.7, -0.4]]))[0, 0]


def test_home_is_clear_of_the_chair_and_a_hand_in_the_occupant_collides() -> None:
    world = get_world()
    scene = parse_scene(_scene(wheelchair={}))
    world.set_scene(scene)
    xy = (0.0, -0.7)
    heading = math.atan2(0.7, 0.0)
    world.set_base(xy[0], xy[1], scene.base_z, heading)
    home = start_configuration(xy, heading)
    assert world.is_valid(home) and world.is_valid_independent(home)
    # turn joint 1 half a turn from Home: the arm swings into the occupant (at the
    # chair's left of the mount)
    into = home.copy()
    into[0] -= math.pi / 2
    assert not world.is_valid(into) and not world.is_valid_independent(into)
    # the same configuration without the chair is free
    world.set_scene(parse_scene(_scene()))
    world.set_base(xy[0], xy[1], 0.0)
    assert world.is_valid(into)


def test_an_arm_below_the_table_top_reaches_over_the_slab_not_through_it() -> None:
    world = get_world()
    kitchen = parse_scene(_scene(table=KITCHEN_TABLE, base_z=0.52 - 0.72, wheelchair={}))
    assert not kitchen.endless_support() and kitchen.floor_z() == pytest.approx(-0.72)
    xy = (0.0, -0.75)
    heading = math.pi / 2
    home = start_configuration(xy, heading)
    world.set_scene(kitchen)
    world.set_base(xy[0], xy[1], kitchen.base_z, heading)
    assert world.is_valid(home), "Home stands beside the table, below its top"
    # the endless plane of the paper's setting would put the mount under the table top
    flat = parse_scene(_scene(base_z=0.52 - 0.72))
    world.set_scene(flat)
    world.set_base(xy[0], xy[1], flat.base_z)
    assert not world.is_valid(home)
    # the empty scene of a kitchen scene keeps its slab and chair; its bound is its own
    empty = empty_scene(kitchen)
    assert empty.table == kitchen.table and empty.wheelchair == kitchen.wheelchair
    assert not empty.obstacles
    config = PlannerConfig()
    assert scene_bound_key(kitchen, config) != scene_bound_key(flat, config)


@pytest.mark.slow
def test_every_counted_path_clears_the_chair_and_occupant_at_the_dense_step() -> None:
    """A dense re-check (0.005 rad) of every counted path of two cells of a kitchen scene:
    no state touches the chair's body or the occupant's margin (the independent check)."""
    grid = Grid(x_min=-0.4, x_max=0.4, y_min=-0.85, y_max=-0.65, nx=2, ny=1)
    kitchen = parse_scene(
        _scene(
            table=KITCHEN_TABLE,
            base_z=0.52 - 0.72,
            wheelchair={"heading": "side_on"},
            grid=grid.model_dump(),
        )
    )
    world = get_world()
    total = 0
    for ix in range(grid.nx):
        paths = cell_paths(kitchen, 0, ix)
        xy = kitchen.grid.points()[0, ix]
        heading = float(kitchen.wheelchair.policy_headings(xy)[0])  # type: ignore[union-attr]
        world.set_scene(kitchen)
        world.set_base(float(xy[0]), float(xy[1]), kitchen.base_z, heading)
        for path in paths.values():
            for a, b in zip(path[:-1], path[1:], strict=True):
                for q in segment_points(np.asarray(a), np.asarray(b), 0.005):
                    assert world.is_valid_independent(q)
            total += 1
    assert total > 0, "the kitchen cells reach something"
    assert arm.HOME is not None


def test_the_family_generator_is_deterministic_and_keeps_obstacles_on_the_table() -> None:
    from ers.scene.generator import (
        FAMILY_BASE_Z_M,
        FAMILY_TARGETS_M,
        family_context,
        random_family_scene,
    )

    seeds = range(3_000_000, 3_000_080)
    scenes = [random_family_scene(1 + i % 9, s) for i, s in enumerate(seeds)]
    assert [s.digest() for s in scenes[:5]] == [
        random_family_scene(1 + i % 9, s).digest() for i, s in enumerate(list(seeds)[:5])
    ]
    family = [s for s in scenes if s.wheelchair is not None]
    paper = [s for s in scenes if s.wheelchair is None]
    assert paper and all(s.table is None and s.base_z == 0.0 for s in paper)
    assert {s.base_z for s in family} == set(FAMILY_BASE_Z_M)
    assert {(s.target.radius, s.target.height) for s in family} == set(FAMILY_TARGETS_M)
    for s in family:
        assert s.table is not None and s.table.is_slab
        assert s.floor_z() == pytest.approx(s.base_z - 0.52)
        for ob in s.obstacles:
            assert s.table.contains(ob.footprint()).all()
    assert all(
        family_context(s).paper == (sc.wheelchair is None)
        for s, sc in zip(seeds, scenes, strict=True)
    )


@pytest.mark.slow
def test_kitchen_labels_are_the_same_with_and_without_the_cover() -> None:
    """The cover knows the slab, the floor and the chair's boxes (moved with each cell):
    it certifies most checks and changes no answer."""
    from ers.exact import LabelOptions, label_cells

    grid = Grid(x_min=-0.6, x_max=0.6, y_min=-0.75, y_max=-0.45, nx=3, ny=2)
    kitchen = parse_scene(
        _scene(
            table={"center": [0.0, 0.15], "size": [2.4, 0.6], "thickness_m": 0.04, "height_m": 0.9},
            base_z=0.52 - 0.9,
            target={"radius": 0.035, "height": 0.25},
            wheelchair={"heading": "side_on"},
            grid=grid.model_dump(),
        )
    )
    cells = [(iy, ix) for iy in range(grid.ny) for ix in range(grid.nx)]
    runs = {
        use: label_cells(
            kitchen, cells, config=PlannerConfig(), bound=None, options=LabelOptions(use_cover=use)
        )
        for use in (False, True)
    }
    off, on = runs[False], runs[True]
    assert on.mask == off.mask and sum(on.cdgt) > 0
    assert on.stats.validity_checks == off.stats.validity_checks
    assert on.stats.cover_certified > 0.3 * on.stats.validity_checks
    assert off.stats.cover_certified == 0


def test_a_profile_whose_box_the_arm_at_home_enters_is_refused_naming_it() -> None:
    """The Home check (ers.robot.home) passes the default profile with the clearances of
    docs/wheelchair.md section 7.3 (less the cover's ~1 cm), agrees with PyBullet on a box
    it refuses, and the labeller refuses such a scene before planning."""
    from ers.errors import SceneError
    from ers.exact import ExactLabeller
    from ers.robot.home import check_home, home_clearances, home_conflict
    from ers.scene.wheelchair import Wheelchair

    gaps = dict(home_clearances(Wheelchair()))
    assert 0.0 < gaps["occupant:thighs_hands"] < 0.015  # docs: 0.015 by the exact primitives
    assert home_conflict(Wheelchair()) is None and home_conflict(Wheelchair(side="left")) is None
    bad = {"body": [{"name": "shelf", "center": [0.0, 0.05, 0.6], "size": [0.1, 0.1, 0.1]}]}
    found = home_conflict(Wheelchair.model_validate(bad))
    assert found is not None and found[0] == ("body", 0) and "shelf" in found[1]
    # unnamed boxes are told apart by their index, not their (empty) names
    clear = {"center": [1.0, 1.0, 0.3], "size": [0.1, 0.1, 0.1]}
    two = {"body": [clear, {"center": [0.0, 0.05, 0.6], "size": [0.1, 0.1, 0.1]}]}
    found = home_conflict(Wheelchair.model_validate(two))
    assert found is not None and found[0] == ("body", 1)
    scene = parse_scene(_scene(wheelchair=bad))
    world = get_world()
    world.set_scene(scene)
    xy = (0.0, -0.7)
    heading = math.atan2(0.7, 0.0)
    world.set_base(xy[0], xy[1], scene.base_z, heading)
    assert not world.is_valid_independent(start_configuration(xy, heading))
    with pytest.raises(SceneError, match=r"wheelchair.body.0 \(shelf\).*Home"):
        check_home(scene)
    with ExactLabeller(processes=1) as lab, pytest.raises(SceneError, match="Home"):
        lab.label_rows(scene, [0])
