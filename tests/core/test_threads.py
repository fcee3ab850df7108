"""Thread pools: ARPACK's dense products on one OpenBLAS thread, PARDISO's solves on MKL's own threads."""
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from freefree.analysis import CaseSpec, EigenSettings, ErdSettings, analyse_case, prepare
from freefree.factor import PardisoFactor, pardiso_available
from freefree.threads import sequential_openblas

from .test_eigen import beam_model


def _threads(api: str) -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["internal_api"] == api]


def test_sequential_openblas_limits_openblas_alone_and_restores_it():
    np.ones(2) @ np.ones(2)                 # numpy's OpenBLAS is loaded
    if pardiso_available():
        PardisoFactor(np.eye(2), symmetric=True)   # and MKL
    before_blas, before_mkl = _threads("openblas"), _threads("mkl")
    with sequential_openblas():
        assert _threads("openblas") and set(_threads("openblas")) == {1}
        assert _threads("mkl") == before_mkl
    assert _threads("openblas") == before_blas


@pytest.mark.skipif(not pardiso_available(), reason="PARDISO (pypardiso + MKL) is not installed")
def test_arpack_solves_run_on_mkl_threads(monkeypatch):
    """Every PARDISO solve inside the ARPACK loop runs with the MKL threads the process has (a limit on
    every BLAS would put them on one, about half as fast on two cores)."""
    PardisoFactor(np.eye(2), symmetric=True)
    outside = _threads("mkl")
    seen = []
    original = PardisoFactor._call

    def recording(self, phase, b):
        if phase == 33:
            seen.append((tuple(_threads("mkl")), tuple(_threads("openblas"))))
        return original(self, phase, b)

    monkeypatch.setattr(PardisoFactor, "_call", recording)
    em = prepare(beam_model(80), ErdSettings((0, 0, 0), (2, 6), [(1, 2), (81, 2)]))
    analyse_case(em, CaseSpec("c", ["dead"], True),
                 EigenSettings(n_modes=10, method="lanczos", backend="pardiso", algorithm="arpack"))
    assert len(seen) > 10
    assert {mkl for mkl, _ in seen} == {tuple(outside)}
    assert any(set(blas) == {1} for _, blas in seen)      # the ARPACK loop's products on one thread
