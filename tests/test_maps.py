"""Map parsing and validation (lfdtui.world.grid)."""

from __future__ import annotations

import numpy as np
import pytest

from lfdtui.errors import LfdError, MapError
from lfdtui.world import ACTIONS, load_map, parse_map, shipped_maps

VALID = ".#P.\n....\nN#..\n"
#         col 0 1 2 3
# row 0:      . # P .      states 0, -, 1, 2
# row 1:      . . . .      states 3, 4, 5, 6
# row 2:      N # . .      states 7, -, 8, 9


def test_valid_map_shape_and_row_major_numbering():
    m = parse_map(VALID, source="maps/valid.txt")
    assert m.shape == (3, 4)
    assert m.n_states == 10
    assert m.name == "valid"
    expected_state_of = np.array([[0, -1, 1, 2], [3, 4, 5, 6], [7, -1, 8, 9]])
    np.testing.assert_array_equal(m.state_of, expected_state_of)
    expected_cells = [
        (0, 0),
        (0, 2),
        (0, 3),
        (1, 0),
        (1, 1),
        (1, 2),
        (1, 3),
        (2, 0),
        (2, 2),
        (2, 3),
    ]
    assert [m.cell(s) for s in range(m.n_states)] == expected_cells
    assert all(m.state(c) == s for s, c in enumerate(expected_cells))
    assert m.preferred == (1,)
    assert m.non_preferred == (7,)
    assert m.goals == (1, 7)
    np.testing.assert_array_equal(m.is_goal, [s in (1, 7) for s in range(10)])
    np.testing.assert_array_equal(m.start_states, [0, 2, 3, 4, 5, 6, 8, 9])
    assert [m.kind(s) for s in (0, 1, 7)] == ["free", "preferred", "non_preferred"]
    assert m.text == VALID


def test_several_goals_of_a_kind_are_listed_in_row_major_order():
    m = parse_map("P.N\n...\nN.P\n")
    assert m.preferred == (0, 8)
    assert m.non_preferred == (2, 6)


@pytest.mark.parametrize("cell", [(0, 1), (2, 1), (-1, 0), (3, 0), (0, 4)])
def test_state_of_a_wall_or_outside_cell_is_an_error(cell):
    m = parse_map(VALID)
    with pytest.raises(ValueError):
        m.state(cell)


def map_error(text: str, source: str = "bad.txt") -> MapError:
    with pytest.raises(MapError) as info:
        parse_map(text, source=source)
    err = info.value
    assert isinstance(err, LfdError)
    assert str(err).startswith(f"{err.where}: {err.message}")
    return err


@pytest.mark.parametrize(
    "text, where",
    [
        ("..P\n..\n...\n", "bad.txt:2:3"),  # short row: first missing cell
        ("..P\n....\n...\n", "bad.txt:2:4"),  # long row: first extra cell
        ("..P\n...\n.\n", "bad.txt:3:2"),
    ],
)
def test_ragged_row(text, where):
    err = map_error(text)
    assert err.where == where
    assert "first row has 3" in err.message


@pytest.mark.parametrize(
    "text, where, char",
    [
        ("..x\nP..\n", "bad.txt:1:3", "x"),
        ("P..\n...\n.o.\n", "bad.txt:3:2", "o"),
        ("P..\n. .\n", "bad.txt:2:2", " "),
        ("p..\n...\n", "bad.txt:1:1", "p"),  # goals are upper case
    ],
)
def test_unknown_character(text, where, char):
    err = map_error(text)
    assert err.where == where
    assert repr(char) in err.message


def test_no_goal_names_the_file():
    # There is no cell to point at: the location is the file itself.
    err = map_error("...\n.#.\n")
    assert err.where == "bad.txt"
    assert "no goal" in err.message


def test_empty_map():
    assert map_error("\n\n").where == "bad.txt"


@pytest.mark.parametrize(
    "text, where",
    [
        ("P#.\n##.\n..N\n", "bad.txt:1:1"),  # walled-in preferred goal
        ("...#\n..#N\n..P#\n", "bad.txt:2:4"),  # N's only open neighbour is a wall/border
        ("PN.\n#..\n", "bad.txt:1:1"),  # only next to another (absorbing) goal
    ],
)
def test_goal_no_free_cell_can_reach(text, where):
    err = map_error(text)
    assert err.where == where
    assert "cannot be reached" in err.message


def test_free_cell_that_can_reach_no_goal():
    err = map_error("P..#.\n...#.\n#####\n")
    assert err.where == "bad.txt:1:5"  # (row 0, col 4), first stranded in row-major order
    assert "(row 0, col 4)" in err.message
    assert "2 such cells" in err.message


def test_free_cell_whose_only_neighbour_is_a_goal_is_valid():
    # (0, 2) can only step onto the goal, which is reaching it.
    m = parse_map(".P.\n###\n")
    assert m.n_states == 3


def test_load_map_file_errors_name_the_path(tmp_path):
    path = tmp_path / "mine.txt"
    path.write_text("P..\n.?.\n", encoding="utf-8")
    with pytest.raises(MapError) as info:
        load_map(path)
    assert info.value.where == f"{path}:2:2"
    with pytest.raises(MapError) as info:
        load_map(tmp_path / "missing.txt")
    assert info.value.where == str(tmp_path / "missing.txt")


def test_load_map_from_path(tmp_path):
    path = tmp_path / "corridor.txt"
    path.write_text("..P\n", encoding="utf-8")
    m = load_map(path)
    assert m.name == "corridor" and m.shape == (1, 3) and m.preferred == (2,)


def test_every_shipped_map_loads_with_one_goal_of_each_kind():
    maps = shipped_maps()
    assert {"default", "large48", "huge128"} <= set(maps)
    for name, text in maps.items():
        m = parse_map(text, source=f"{name}.txt")
        assert m.name == name
        assert len(m.preferred) == 1 and len(m.non_preferred) == 1, name
        assert load_map(name).shape == m.shape


def test_default_map_is_about_10x10_with_both_goal_kinds():
    m = load_map("default")
    rows, cols = m.shape
    assert 8 <= rows <= 13 and 8 <= cols <= 13
    assert m.preferred and m.non_preferred
    assert set(m.preferred).isdisjoint(m.non_preferred)


@pytest.mark.parametrize("name, shape", [("large48", (48, 48)), ("huge128", (128, 128))])
def test_large_maps(name, shape):
    m = load_map(name)
    assert m.shape == shape
    assert m.n_states == int((m.grid != "#").sum())


def test_direction_between_two_cells():
    from lfdtui.world.grid import direction

    assert [direction((3, 4), b) for b in ((2, 4), (4, 4), (3, 3), (3, 5))] == list(ACTIONS)
    assert direction((3, 4), (3, 4)) is None  # the robot bumped into a wall
    assert direction((3, 4), (1, 4)) is None and direction((3, 4), (2, 5)) is None


def _open_map(side: int) -> str:
    rows = ["#" * side] + ["#" + "." * (side - 2) + "#" for _ in range(side - 2)] + ["#" * side]
    rows[1] = "#P" + "." * (side - 4) + "N#"
    return "\n".join(rows) + "\n"


def test_a_map_beyond_what_a_fit_can_take_is_refused_naming_it_and_the_bound(tmp_path):
    from lfdtui.world.grid import MAX_MAP_STATES

    big = tmp_path / "big.txt"
    big.write_text(_open_map(700))  # a 700 x 700 map made 10 MB log lines
    with pytest.raises(MapError) as refused:
        load_map(big)
    assert refused.value.where == str(big)
    assert f"has {698 * 698} cells that are not walls" in refused.value.message
    assert f"at most {MAX_MAP_STATES}" in refused.value.message
    assert parse_map(_open_map(130)).n_states == MAX_MAP_STATES  # the bound itself is a map
