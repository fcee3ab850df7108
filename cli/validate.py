"""`freefree validate`: the paper's two beam benchmarks (docs/method.md section 8), FE and semi-analytical.

The FE beam (10 elements) is written to files with a job spec and run through the same code path as a
job (jobs.runners.run_job); the semi-analytical Lagrange series comes from
freefree.validation.semianalytic. Both are printed beside the published values.
"""
from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from freefree.builders.beam2d import planar_beam
from freefree.formats.drawing import write_drawing
from freefree.formats.matrices import write_dof_table, write_mtx
from freefree.validation.semianalytic import beam_series
from schemas.spec import parse_spec_json
from jobs.inputs import local_resolver
from jobs.runners import run_job

LENGTH, MU, EI, N_COMPRESSION, N_ELEMENTS = 1.0, 10.0, 1000.0, 2000.0, 10
CSETS = {"ends": [[1, 2], [11, 2]], "clamped": [[1, 2], [1, 6]]}

# docs/method.md section 8, benchmark 1, Hz, modes 1-8 (None: not published)
PUBLISHED = {
    ("ends", "unloaded", "semi-analytical"): [0, 0, 35.61, 98.16, 192.42, 318.09, 475.17, 663.66],
    ("ends", "dead", "semi-analytical"): [7.84, 0, 31.88, 95.30, 189.95, 315.81, 473.02, 661.60],
    ("ends", "dead-controlled", "semi-analytical"): [0, 0, 31.88, 95.72, 189.95, 315.94, 473.02, 661.66],
    ("ends", "dead-controlled", "FE"): [0, 0, 31.88, 95.74, 190.12, 316.70, 475.42, 667.79],
}
PUBLISHED_CONTROL_STIFFNESS = {"ends": 2000.0}
CASES = [("unloaded", [], False), ("dead", ["dead"], False), ("dead-controlled", ["dead"], True)]


def write_beam_example(folder: Path, cset: str = "ends", name: str = "beam benchmark 1") -> Path:
    """Write the benchmark beam's matrices, DOF table and a job spec into ``folder``; return the spec."""
    folder.mkdir(parents=True, exist_ok=True)
    beam = planar_beam(n_elements=N_ELEMENTS, length=LENGTH, mass_per_length=MU, EI=EI,
                       compression=N_COMPRESSION)
    data = folder / "beam"
    data.mkdir(exist_ok=True)
    write_dof_table(data / "dofs.csv", beam.dofs)
    write_mtx(data / "M.mtx", beam.mass)
    write_mtx(data / "K.mtx", beam.stiffness)
    write_mtx(data / "KG.mtx", beam.geometric_stiffness["dead"])
    write_drawing(data / "drawing.csv", beam.drawing)        # for viewers: "model": {"drawing": {"path": ...}}
    spec = {
        "name": name,
        "model": {"dof_table": {"path": "beam/dofs.csv"}, "mass": {"path": "beam/M.mtx"},
                  "stiffness": {"path": "beam/K.mtx"},
                  "geometric_stiffness": {"dead": {"path": "beam/KG.mtx"}}},
        "erd": {"point": [0, 0, 0], "components": [2, 6], "cset": CSETS[cset]},
        "control": {"enabled": True, "method": "force"},
        "eigen": {"n_modes": 8},
        "cases": [{"name": n, "prestress": p, "control": c} for n, p, c in CASES],
    }
    path = folder / f"beam_benchmark_{1 if cset == 'ends' else 2}.json"
    path.write_text(json.dumps(spec, indent=2) + "\n")
    return path


@dataclass
class Row:
    benchmark: int
    case: str
    source: str
    frequencies: list[float]
    unstable: list[bool]
    control_stiffness: float | None
    published: list[float] | None
    max_rigid_hz: float | None = None


def fe_rows(cset: str, workdir: Path) -> tuple[list[Row], dict]:
    spec_path = write_beam_example(workdir / cset, cset)
    spec = parse_spec_json(spec_path.read_text())
    result = run_job(spec, local_resolver(spec_path.parent))
    rows = []
    for case in result["cases"]:
        ctrl = case.get("control")
        rows.append(Row(1 if cset == "ends" else 2, case["name"], "FE, 10 elements",
                        [m["frequency_hz"] for m in case["modes"]], [m["unstable"] for m in case["modes"]],
                        ctrl["moment_stiffness"][1][1] if ctrl else None,
                        PUBLISHED.get((cset, case["name"], "FE")), case["max_rigid_frequency_hz"]))
    return rows, result


def series_rows(cset: str) -> list[Row]:
    rows = []
    for name, prestress, control in CASES:
        axial = -N_COMPRESSION if prestress else 0.0
        r = beam_series(length=LENGTH, mu=MU, EI=EI, axial_force=axial, cset=cset, control=control, n_modes=8)
        rows.append(Row(1 if cset == "ends" else 2, name, "semi-analytical", r.frequencies_hz.tolist(),
                        r.unstable.tolist(), r.control_stiffness if control else None,
                        PUBLISHED.get((cset, name, "semi-analytical"))))
    return rows


def validation_rows() -> list[Row]:
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        for cset in ("ends", "clamped"):
            rows += series_rows(cset)
            rows += fe_rows(cset, Path(tmp))[0]
    return rows


def _cell(f: float, unstable: bool) -> str:
    return f"{f:.2f}" + ("u" if unstable else "")


def format_table(rows: list[Row]) -> str:
    head = "| bench | case | source | C (N m) | " + " | ".join(str(i) for i in range(1, 9)) + " | match |"
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        cells = [_cell(f, u) for f, u in zip(r.frequencies, r.unstable)]
        match = ""
        if r.published is not None:
            ok = [f"{f:.2f}" == f"{p:.2f}" for f, p in zip(r.frequencies, r.published)]
            match = "all" if all(ok) else "off: " + ", ".join(str(i + 1) for i, o in enumerate(ok) if not o)
        c = "" if r.control_stiffness is None else f"{r.control_stiffness:.2f}"
        lines.append(f"| {r.benchmark} | {r.case} | {r.source} | {c} | " + " | ".join(cells) + f" | {match} |")
        if r.published is not None:
            lines.append(f"| {r.benchmark} | {r.case} | published | "
                         f"{PUBLISHED_CONTROL_STIFFNESS.get('ends', '') if r.control_stiffness else ''} | "
                         + " | ".join(f"{p:.2f}" for p in r.published) + " | |")
    rigid = [r for r in rows if r.max_rigid_hz is not None and r.control_stiffness is not None]
    lines.append("")
    lines.append("u: unstable (negative eigenvalue). Controlled rigid-body frequencies (FE): " + ", ".join(
        f"benchmark {r.benchmark} {r.max_rigid_hz:.1e} Hz" for r in rigid))
    return "\n".join(lines)


def main() -> int:
    rows = validation_rows()
    print(format_table(rows))
    return 0
