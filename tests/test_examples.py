"""The README's example scripts run, on coarse meshes, and print what the README says they print."""
import runpy
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_box_tank_example_prints_the_tables_beside_the_series(capsys):
    main = runpy.run_path(str(EXAMPLES / "box_tank.py"))["main"]
    results = main(4)
    out = capsys.readouterr().out
    assert out.count("published diag(0, 0, 0, -7.848, -7.848, 0)") == 2
    assert "potential-flow series vs freefree" in out and "clamped tank sloshing" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("1st lateral sloshing, control"))
    series, rigid = (float(v) for v in line.split()[4:6])
    assert abs(rigid / series - 1) < 0.05                    # n = 4 is coarse; n = 12 is within 0.5 %
    for walls in ("rigid", "flexible"):
        types = [m["type"] for m in results[walls]["control"]["modes"]]
        assert types[:6] == ["rigid"] * 6 and "fluid" in types
    assert np.isfinite([m["frequency_hz"] for m in results["flexible"]["free"]["modes"]]).all()


def test_box_tank_analysis_example_runs_free_and_controlled_with_its_shapes(tmp_path, capsys):
    """``freefree example box_tank DIR`` writes the flexible tank's matrices, its walls' drawing and an analysis
    spec with mode shapes; ``freefree run`` solves it: the free case has the two pendulum modes, the controlled
    one none, and each case's shapes download holds the walls (edges) and the free surface."""
    import json

    from cli.main import main
    from freefree.shapes import decode
    assert main(["example", "box_tank", str(tmp_path), "--mesh", "4"]) == 0
    spec = tmp_path / "box_tank.json"
    assert main(["run", str(spec), "-o", str(tmp_path / "result.json"), "--shapes-dir", str(tmp_path)]) == 0
    capsys.readouterr()
    result = json.loads((tmp_path / "result.json").read_text())
    free, controlled = result["cases"]
    assert (free["name"], controlled["name"]) == ("free", "controlled")
    assert sum(m["unstable"] for m in free["modes"]) == 2 and not any(m["unstable"] for m in controlled["modes"])
    for case in result["cases"]:
        header, values = decode(Path(case["shapes"]["file"]).read_bytes())
        assert values.shape[0] == 8 and header["components"] == [1, 2, 3, 4, 5, 6]
        surface = header["free_surface"]
        assert header["edges"] and surface["grids"] and len(surface["heights"]) == 8
        assert len(surface["heights"][0]) == len(surface["grids"]) == len(surface["xyz"])
        assert [m["frequency_hz"] for m in header["modes"]] == [m["frequency_hz"] for m in case["modes"][:8]]
