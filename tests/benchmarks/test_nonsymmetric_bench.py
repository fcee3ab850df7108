"""The nonsymmetric eigen benchmark runs at a small size, each pair of solvers agrees, and freefree's
eigenvalues are the exact ones of the stored pencil."""
import re


def test_nonsymmetric_benchmark_runs_and_the_solvers_agree(capsys):
    from benchmarks.nonsymmetric_eigen import main
    assert main(["--elements", "110", "--dofs", "2500", "--modes", "12"]) == 0
    out = capsys.readouterr().out
    assert "LAPACK ggev, every pair (baseline)" in out and "scipy eigs" in out
    diffs = [float(x) for x in re.findall(r"max relative difference ([0-9.e+-]+)", out)]
    assert len(diffs) == 2 and max(diffs) < 1e-6, out
    superlu = float(re.search(r"SuperLU ([0-9.e+-]+)\)", out).group(1))
    assert superlu < 1e-6, out
    exact = float(re.search(r"freefree as installed: max relative error ([0-9.e+-]+)", out).group(1))
    assert exact < 1e-10, out
