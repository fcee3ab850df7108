"""The embedded default: ``freefree serve`` with no broker (filesystem transport, SQLite backend), no Redis."""
from __future__ import annotations

import json
import subprocess
import sys

import httpx
import numpy as np
import pytest

from tests.service.conftest import REPO, base_env
from tests.service.test_api import freqs, local_result

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]


def test_embedded_serve_and_submit(serve_embedded, beam_spec, tmp_path):
    url = serve_embedded["url"]
    ready = httpx.get(url + "/readyz", timeout=5).json()
    assert ready["broker"] == "embedded filesystem"
    out = tmp_path / "result.json"
    p = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(beam_spec), "--server", url, "-o", str(out),
                        "--timeout", "60"], env=base_env(), cwd=REPO, capture_output=True, text=True, timeout=90)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "dead-controlled: 0.00, 0.00, 31.88" in p.stdout
    remote, local = freqs(json.loads(out.read_text())), freqs(local_result(beam_spec))
    for name in local:
        np.testing.assert_allclose(remote[name], local[name], rtol=1e-9, atol=1e-9)
    jobs = httpx.get(url + "/v1/jobs", timeout=5).json()["jobs"]
    assert jobs[0]["status"] == "succeeded"
    data = serve_embedded["root"] / "data"
    assert (data / "freefree.sqlite").is_file() and (data / "results" / f"{jobs[0]['id']}.json").is_file()


def test_embedded_submit_reports_bad_input(serve_embedded, tmp_path):
    spec = tmp_path / "bad.json"
    (tmp_path / "M.npy").write_bytes(b"not numpy")
    spec.write_text(json.dumps({"model": {"dof_table": {"path": "d.csv"}, "mass": {"path": "M.npy"},
                                          "stiffness": {"path": "M.npy"}}, "erd": {"cset": [[1, 2]]}}))
    (tmp_path / "d.csv").write_text("grid,component,x,y,z\n1,2,0,0,0\n")
    p = subprocess.run([sys.executable, "-m", "cli.main", "submit", str(spec), "--server", serve_embedded["url"]],
                       env=base_env(), cwd=REPO, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "magic" in p.stderr, p.stderr
