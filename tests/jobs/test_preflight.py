"""Pre-flight checks (jobs.preflight) on files beside the spec, as ``freefree run`` makes them: the same
rules the API applies to uploads (tested there through the routes), before any solve."""
import json
import subprocess
import sys
import time

import pytest

from cli.validate import write_beam_example
from jobs.preflight import LocalCatalog, PreflightError, check_dofs, check_liquid_mesh, check_spec
from schemas.spec import parse_spec


@pytest.fixture
def beam(tmp_path):
    path = write_beam_example(tmp_path)
    return path, json.loads(path.read_text())


def test_a_good_spec_passes_and_each_file_is_read_once(beam):
    path, body = beam
    catalog = LocalCatalog(path.parent)
    check_spec(parse_spec(body), catalog, max_frequencies=100)
    assert {k[0].rsplit("/", 1)[-1] for k in catalog._seen} == {"dofs.csv", "M.mtx", "K.mtx", "KG.mtx"}


def test_a_dof_missing_from_the_table_is_named_with_its_place_in_the_spec(beam):
    path, body = beam
    body["eigen"]["shape_dofs"] = [[999, 3]]
    with pytest.raises(Exception) as err:
        check_dofs(parse_spec(body), LocalCatalog(path.parent))
    assert "eigen.shape_dofs" in str(err.value) and "999" in str(err.value)


def test_sizes_kinds_and_the_frequency_limit(beam, tmp_path):
    path, body = beam
    spec = parse_spec({**body, "model": {**body["model"], "mass": body["model"]["dof_table"]}})
    with pytest.raises(PreflightError, match=r"model.mass: .* is a DOF table, not a matrix"):
        check_spec(spec, LocalCatalog(path.parent), max_frequencies=100)
    frf = {"frequencies": {"start": 1.0, "stop": 10.0, "count": 500},
           "excitation": [{"dof": [2, 2], "amplitude": 1.0}], "outputs": [{"name": "a", "dof": [2, 2]}]}
    with pytest.raises(PreflightError, match=r"frf.frequencies: 500 points is more than the configured limit of 100"):
        check_spec(parse_spec({**body, "frf": frf}), LocalCatalog(path.parent), max_frequencies=100)
    spec = parse_spec({**body, "model": {**body["model"], "mass": {"id": "mat_" + "0" * 32}}})
    with pytest.raises(PreflightError) as err:
        check_spec(spec, LocalCatalog(path.parent), max_frequencies=100)
    assert err.value.code == "id_reference"


def test_the_cli_refuses_a_bad_dof_before_it_solves(beam):
    """``freefree run`` stops at pre-flight: the error names the FRF output's DOF, and no case was solved."""
    path, body = beam
    body["frf"] = {"frequencies": {"start": 1.0, "stop": 10.0, "count": 5},
                   "excitation": [{"dof": [2, 2], "amplitude": 1.0}], "outputs": [{"name": "tip", "dof": [4242, 2]}]}
    path.write_text(json.dumps(body))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "cli.main", "run", str(path)], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert "frf.outputs[tip].dof" in out.stderr and "4242" in out.stderr, out.stderr
    assert time.perf_counter() - t0 < 60


def liquid_spec(shape, dims, mesh, fill_height=2.0):
    return parse_spec({"type": "liquid", "name": "tank", "liquid": {
        "shape": shape, "dims": dims, "fill_height": fill_height, "density": 1000, "gravity": 9.81,
        **({"mesh": mesh} if mesh is not None else {}), "on_grid": {"grid": 1, "position": [0, 0, 0]}}})


def test_a_liquid_mesh_beyond_the_work_limit_is_refused_naming_the_finest_within_it(tmp_path):
    """A cylinder at mesh 40 would take about 6.5e13 operations (some twenty minutes); refused at once with
    the finest mesh that fits (30), as is a box of absurd aspect, whose mesh would not even fit in memory;
    the default meshes and a box at mesh 40 pass."""
    from freefree.fluids.liquid import condensation_work
    catalog = LocalCatalog(tmp_path)
    t0 = time.monotonic()
    with pytest.raises(PreflightError, match=r"liquid.mesh: 40 gives .* operations .* use mesh 30 or coarser"):
        check_spec(liquid_spec("cylinder", [1.0, 3.0], 40), catalog, 1000)
    with pytest.raises(PreflightError, match=r"liquid.mesh: 12 gives"):
        check_spec(liquid_spec("box", [1.0e4, 1.0e-4, 3.0], 12), catalog, 1000)
    assert time.monotonic() - t0 < 2.0
    for shape, dims, mesh in (("cylinder", [1.0, 3.0], None), ("box", [1.0, 1.0, 3.0], None),
                              ("box", [1.0, 1.0, 3.0], 40), ("cylinder", [1.0, 3.0], 30)):
        check_spec(liquid_spec(shape, dims, mesh), catalog, 1000)
    assert condensation_work("cylinder", [1.0, 3.0], 2.0, 31).too_large
    # no mesh given: the message says so, and finds the finest that fits from the default down
    with pytest.raises(PreflightError, match=r"liquid.mesh: the default gives .* use mesh [2-9] or coarser"):
        check_spec(liquid_spec("box", [100.0, 1.0, 3.0], None), catalog, 1000)
    # a tank of absurd proportions is too large at every mesh
    with pytest.raises(PreflightError, match=r"even mesh 2 is too large"):
        check_spec(liquid_spec("box", [1e-4, 1e-4, 1e4], 2, fill_height=1e4), catalog, 1000)


def test_a_wall_mesh_liquid_counts_its_wall_columns():
    """On a wall mesh the w set has 3 columns per wet wall node, which the work counts: a box at mesh 30 is
    refused there (3.2e13 operations, 26 GiB) though it passes on one grid (6 columns)."""
    rigid = liquid_spec("box", [1.0, 1.0, 3.0], 30)
    check_liquid_mesh(rigid)
    wall = parse_spec({"type": "liquid", "name": "tank", "liquid": {
        "shape": "box", "dims": [1.0, 1.0, 3.0], "fill_height": 2.0, "density": 1000, "gravity": 9.81, "mesh": 30,
        "on_wall_mesh": {"dof_table": {"id": "mat_walls"}}, "erd_point": [0, 0, 0]}})
    with pytest.raises(PreflightError, match=r"wall columns .* use mesh \d+ or coarser"):
        check_liquid_mesh(wall)



@pytest.mark.parametrize("where, value, message", [
    (("eigen", "rigid_tol_hz"), 1e300, "less than or equal to 1"),
    (("eigen", "shift_hz"), 1e300, "less than or equal to 1000000"),
    (("frf", "frequencies", "stop"), 1e300, "less than or equal to 1000000"),
    (("frf", "frequencies", "values"), [1.0, -2.0], "greater than or equal to 0"),
    (("frf", "excitation", 0, "amplitude"), 1e308, "less than or equal to 100000000000000000000"),
    (("frf", "damping", "modal"), 1e300, "less than or equal to 10"),
    (("erd", "point"), [1e300, 0.0, 0.0], "less than or equal to 1000000"),
])
def test_numbers_far_outside_a_structures_range_are_refused_naming_the_field(beam, where, value, message):
    """Finite but absurd values (a rigid tolerance that would type every pendulum mode rigid, frequencies
    whose squares overflow, an excitation whose response does) are refused by the spec, naming the field."""
    from pydantic import ValidationError
    spec = json.loads(json.dumps(beam[1]))
    spec["frf"] = {"frequencies": {"start": 1.0, "stop": 100.0, "count": 10}, "damping": {"modal": 0.01},
                   "excitation": [{"dof": [11, 2], "amplitude": 1.0}], "outputs": [{"name": "a", "dof": [11, 2]}]}
    node = spec
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    with pytest.raises(ValidationError, match=message) as err:
        parse_spec(spec)
    assert ".".join(str(k) for k in where) in str(err.value).replace(".values.1", ".values")


def test_a_tank_beyond_the_physical_range_is_refused_by_the_spec():
    from pydantic import ValidationError
    for dims, density, gravity in (([1e300, 3.0], 1000, 9.81), ([1e-300, 3.0], 1000, 9.81),
                                   ([1.0, 3.0], 1e300, 9.81), ([1.0, 3.0], 1000, 1e300)):
        with pytest.raises(ValidationError, match=r"liquid\.liquid\.(dims|density|gravity)"):
            parse_spec({"type": "liquid", "name": "t", "liquid": {
                "shape": "cylinder", "dims": dims, "fill_height": 1.0, "density": density, "gravity": gravity,
                "on_grid": {"grid": 1, "position": [0, 0, 0]}}})


def test_a_spec_error_echoes_at_most_a_line_of_an_unknown_key(beam):
    from schemas.spec_errors import spec_errors_message
    from pydantic import ValidationError
    spec = json.loads(json.dumps(beam[1]))
    spec["eigen"]["k" * 1_000_000] = 1
    with pytest.raises(ValidationError) as err:
        parse_spec(spec)
    message = spec_errors_message(err.value.errors())
    assert "unknown field" in message and len(message) < 400
