import numpy as np
import pytest

from freefree.dofsets import DofTable, _plain_rows
from freefree.errors import InputError


def table():
    return DofTable([1, 1, 2, 2], [2, 6, 2, 6], [[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]])


def test_indices_follow_set_order():
    assert table().indices([(2, 6), (1, 2)]).tolist() == [3, 0]


def test_duplicate_dof_is_named():
    with pytest.raises(InputError, match=r"row 3: duplicate DOF grid 1 component 2"):
        DofTable([1, 1, 1], [2, 6, 2], [[0, 0, 0]] * 3)


def test_component_out_of_range_is_named():
    with pytest.raises(InputError, match=r"row 2: component 7 of grid 1 is not in 0..6"):
        DofTable([1, 1], [2, 7], [[0, 0, 0]] * 2)


def test_grid_at_two_positions():
    with pytest.raises(InputError, match="grid 1 is listed at two different positions"):
        DofTable([1, 1], [2, 6], [[0, 0, 0], [1, 0, 0]])


def test_unknown_grid_and_dof_in_a_set():
    t = table()
    with pytest.raises(InputError, match="erd.cset: grid 9 is not in the DOF table"):
        t.indices([(9, 2)], what="erd.cset")
    with pytest.raises(InputError, match=r"erd.cset: grid 1 component 3 \(translation z\) is not in the DOF table"):
        t.indices([(1, 3)], what="erd.cset")
    with pytest.raises(InputError, match="listed twice"):
        t.indices([(1, 2), (1, 2)])


def test_csv_round_trip_and_errors():
    t = table()
    back = DofTable.from_csv_text(t.to_csv())
    assert back.grid.tolist() == t.grid.tolist() and back.xyz.tolist() == t.xyz.tolist()
    with pytest.raises(InputError, match="header"):
        DofTable.from_csv_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match="line 2"):
        DofTable.from_csv_text("grid,component,x,y,z\n1,two,0,0,0\n")
    with pytest.raises(InputError, match="expected 5 columns"):
        DofTable.from_csv_text("grid,component,x,y,z\n1,2,0,0\n")


def test_csv_fast_and_row_by_row_reads_agree_and_bad_rows_are_named_by_line():
    """numpy's parser reads plain rows; anything else goes to the row-by-row reader, which names the line:
    both give the same table where both can read it."""
    rng = np.random.default_rng(2)
    grid = np.repeat(np.arange(1, 201), 6)
    comp = np.tile(np.arange(1, 7), 200)
    xyz = np.repeat(rng.standard_normal((200, 3)), 6, axis=0)
    t = DofTable(grid, comp, xyz)
    text = t.to_csv()
    for variant in (text, text.replace("\n", "\r\n"), text.replace(",", " , "), text + "\n\n"):
        assert _plain_rows(variant.split("\n", 1)[1]) is not None        # numpy's parser read it
        back = DofTable.from_csv_text(variant)
        np.testing.assert_array_equal(back.xyz, xyz)
        np.testing.assert_array_equal(back.grid, grid)
    quoted = DofTable.from_csv_text(text.replace("\n1,", '\n"1",', 1))      # quotes: the row reader
    for odd in ("1.0,1,0,0,0\n", "1,1,0,0,0,\n", "1,1," + "0" * 200_000 + "1,0,0\n", "1_0,1,0,0,0\n"):
        assert _plain_rows(odd) is None                                  # left to the row reader
    np.testing.assert_array_equal(quoted.xyz, xyz)
    rows = text.splitlines()
    for line, bad, message in ((5, "4,2,0,0,0,9", "line 5: expected 5 columns"),
                               (7, "6,1.5,0,0,0", "line 7: cannot read"),
                               (3, "0,1,0,0,0", "line 3: grid id 0 is not a grid id")):
        broken = "\n".join(rows[:line - 1] + [bad] + rows[line:]) + "\n"
        with pytest.raises(InputError, match=message):
            DofTable.from_csv_text(broken)


def test_a_field_over_the_csv_limit_is_an_input_error_naming_its_line():
    with pytest.raises(InputError, match=r"line 1: not a CSV row of grid,component"):
        DofTable.from_csv_text('"' + "g" * 200_000 + '",component,x,y,z\n1,1,0,0,0\n')
    with pytest.raises(InputError, match=r"line 3: not a CSV row of grid,component"):
        DofTable.from_csv_text('grid,component,x,y,z\n1,1,0,0,0\n"' + "1" * 200_000 + '",1,0,0,0\n')


def test_csv_line_endings_of_every_platform_are_read():
    """\\n, \\r\\n and a lone \\r (an old Mac or Excel "CSV (Macintosh)" export), and a header ended otherwise
    than its rows: every row is read, none is skipped."""
    rows = ["grid,component,x,y,z", "1,1,0,0,0", "2,1,1,0,0", "3,1,2,0,0"]
    for text in ("\n".join(rows), "\r\n".join(rows), "\r".join(rows), rows[0] + "\r" + "\n".join(rows[1:])):
        assert DofTable.from_csv_text(text + "\n").grid.tolist() == [1, 2, 3]


def test_an_error_echoes_at_most_a_line_of_what_it_refuses():
    header = ",".join(f"c{i}" for i in range(100_000))
    with pytest.raises(InputError) as err:
        DofTable.from_csv_text(header + "\n1,1,0,0,0\n")
    assert len(str(err.value)) < 400 and "characters)" in str(err.value)
    with pytest.raises(InputError) as err:
        DofTable.from_csv_text("grid,component,x,y,z\n1,1,0,0,0\n2,x" + ",0" * 50_000 + "\n")
    assert len(str(err.value)) < 400
