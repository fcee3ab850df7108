"""The drawing format (freefree.formats.drawing): what it accepts, what it refuses with a named line, and
the edges a viewer draws."""
import pytest

from freefree.errors import InputError
from freefree.formats.drawing import Drawing, csv_kind, read_drawing


def test_lines_triangles_and_quads_give_their_distinct_edges():
    d = Drawing.from_csv_text("g1,g2,g3,g4\n1,2\n2,3,4\n3,4,5,6\n\n")
    assert d.elements.tolist() == [[1, 2, -1, -1], [2, 3, 4, -1], [3, 4, 5, 6]]
    assert d.edges().tolist() == [[1, 2], [2, 3], [2, 4], [3, 4], [3, 6], [4, 5], [5, 6]]
    assert Drawing.from_csv_text(d.to_csv()).elements.tolist() == d.elements.tolist()
    assert Drawing.from_csv_text("grid_a,grid_b\n7,8\n").edges().tolist() == [[7, 8]]


@pytest.mark.parametrize("text, message", [
    ("", "empty file"),
    ("grid,component,x,y,z\n1,1,0,0,0\n", "expected g1,g2,g3,g4"),
    ("g1,g2,g3,g4\n1\n", "line 2: expected 2 to 4 grid ids"),
    ("g1,g2,g3,g4\n1,2,3,4,5\n", "line 2: expected 2 to 4"),
    ("g1,g2,g3,g4\n1,,3\n", "line 2: expected 2 to 4"),
    ("g1,g2,g3,g4\n1,x\n", "line 2: cannot read"),
    ("g1,g2,g3,g4\n1,0\n", "grid ids must be 1 to"),
    ("grid_a,grid_b\n1,2,3\n", "expected 2 to 2 grid ids"),
])
def test_bad_drawings_are_refused_naming_the_line(text, message):
    with pytest.raises(InputError, match=message):
        Drawing.from_csv_text(text, source="d.csv")


def test_the_header_tells_a_drawing_from_a_dof_table(tmp_path):
    assert csv_kind(b"g1,g2,g3,g4\n1,2\n") == "drawing" and csv_kind(b"\xef\xbb\xbfgrid_a,grid_b\n") == "drawing"
    assert csv_kind(b"grid,component,x,y,z\n") == "dof_table" and csv_kind(b"") == "dof_table"
    (tmp_path / "d.csv").write_bytes(b"\x80\x81")
    with pytest.raises(InputError, match="not a text CSV"):
        read_drawing(tmp_path / "d.csv")


def test_a_field_over_the_csv_limit_is_an_input_error_naming_its_line():
    text = 'g1,g2,g3,g4\n1,2\n"' + "1" * 200_000 + '",2\n'
    with pytest.raises(InputError, match=r"line 3: not a CSV row of grid ids"):
        Drawing.from_csv_text(text)


def test_a_lone_carriage_return_ends_a_line():
    assert Drawing.from_csv_text("g1,g2,g3,g4\r1,2\r2,3,4\r").elements.tolist() == [[1, 2, -1, -1], [2, 3, 4, -1]]
