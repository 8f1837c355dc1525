"""ROS maps as the known world: map_server's pixel rules, cells merged into boxes, bad files."""

import numpy as np
import pytest
from PIL import Image

from twinnav.cli import main
from twinnav.errors import ScenarioError
from twinnav.sim.rosmap import (
    OccupancyMap,
    load_map,
    occupied_boxes,
    pixels_to_cells,
    world_from_map,
)


def _write(tmp_path, text: str, pixels=None):
    if pixels is not None:
        Image.fromarray(np.asarray(pixels, np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text(text)
    return tmp_path / "m.yaml"


def test_trinary_pixels_follow_map_server_and_the_top_row_is_the_far_edge():
    pixels = [[0, 254], [205, 128]]  # top row first, as the image stores it
    cells = pixels_to_cells(pixels, occupied=0.65, free=0.196)
    assert cells.tolist() == [[-1, -1], [100, 0]]  # 205: unknown, 128: between thresholds
    assert pixels_to_cells(pixels, negate=True).tolist() == [[100, -1], [0, 100]]  # light: full
    raw = pixels_to_cells([[0, 100, 200]], mode="raw")
    assert raw.tolist() == [[0, 100, -1]]


def test_occupied_cells_merge_into_few_rectangles():
    cells = np.zeros((5, 6), np.int8)
    cells[1:4, 1:3] = 100  # a 3 x 2 block
    cells[0, 5] = 100  # a lone cell
    assert occupied_boxes(cells) == [(0, 5, 1, 1), (1, 1, 3, 2)]


def test_a_map_with_a_pillar_gives_its_box_in_the_arena_frame(tmp_path):
    pixels = np.full((20, 30), 254, np.uint8)
    pixels[5:9, 10:12] = 0  # image rows 5..8 from the top = cell rows 11..14
    path = _write(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n", pixels)
    grid = load_map(path)
    assert grid.cells.shape == (20, 30) and grid.size == pytest.approx((3.0, 2.0))
    world = world_from_map(grid, start=(1.5, 2.5, 0.3), goal=(3.5, 3.5))
    sc = world.scenario
    assert world.offset == pytest.approx((1.0, 2.0))
    (box,) = sc.obstacles
    assert (box.x, box.y, box.length, box.width) == pytest.approx((1.1, 1.3, 0.2, 0.4))
    assert sc.robot == pytest.approx((0.5, 0.5, 0.3)) and sc.goal == pytest.approx((2.5, 1.5))


@pytest.mark.parametrize(
    "text, words",
    [
        ("resolution: 0.1\norigin: [0, 0, 0]\n", "image: missing required key"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution: must be positive"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n", "origin: expected [x, y, yaw]"),
        ("image: none.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "image file not found"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", "mode: must be"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfoo: 1\n", "foo: unknown key"),
        ("image: [\n", "invalid YAML"),
    ],
)
def test_bad_map_files_are_one_line_naming_the_key(tmp_path, text, words):
    path = _write(tmp_path, text, np.full((4, 4), 254))
    with pytest.raises(ScenarioError) as err:
        load_map(path)
    assert words in str(err.value) and str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_unusable_grids_are_refused():
    free = np.zeros((4, 4), np.int8)
    with pytest.raises(ScenarioError, match="rotated map origin"):
        world_from_map(OccupancyMap(0.1, (0.0, 0.0, 0.5), free))
    with pytest.raises(ScenarioError, match="no known"):
        world_from_map(OccupancyMap(0.1, (0.0, 0.0, 0.0), np.full((4, 4), -1, np.int8)))
    with pytest.raises(ScenarioError, match="outside the map"):
        world_from_map(OccupancyMap(0.1, (0.0, 0.0, 0.0), free), start=(5.0, 0.2, 0.0))


def test_twin_with_a_missing_map_is_one_line_and_exit_2(tmp_path, capsys):
    rc = main(["twin", "--method", "td3", "--map", str(tmp_path / "nope.yaml"), "--goal", "1,1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "map file not found" in err[0]
