"""Fixtures of the jobs layer's tests."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli.examples import write_launcher_job


@pytest.fixture(scope="module")
def launcher(tmp_path_factory) -> Path:
    """The launcher example with both parts reduced in the job (launcher_reduced.json), a coarse FRF."""
    folder = tmp_path_factory.mktemp("launcher")
    path = write_launcher_job(folder)["reduced"]
    spec = json.loads(path.read_text())
    spec["frf"]["frequencies"]["count"] = 40
    path.write_text(json.dumps(spec))
    return path
