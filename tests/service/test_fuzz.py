"""schemathesis fuzzing of the OpenAPI spec: no input gives a 500."""
from __future__ import annotations

import shutil
import tempfile

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402

from service.main import create_app  # noqa: E402
from jobs.settings import Settings  # noqa: E402

pytestmark = [pytest.mark.service, pytest.mark.timeout(300)]

_DATA = tempfile.mkdtemp(prefix="freefree-fuzz-")
app = create_app(Settings(_env_file=None, broker_url=None, data_dir=_DATA, max_upload_bytes=1 << 20))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    shutil.rmtree(_DATA, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
def test_no_server_error(case):
    case.call_and_validate(checks=[not_a_server_error])


# -- schemathesis against a real ``freefree serve`` with API keys --------------------------------------------
# Every built-in check (5xx, status codes, content types, response schemas and headers, 405 + Allow,
# authentication, negative and positive data). A schema-valid spec can still be refused with 422 (its
# cross-field rules, references to uploads that do not exist), as the OpenAPI document declares, so 422 is
# an expected answer to positive data.
_ST_CONFIG = """
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "401", "403", "404", "409", "422", "429"]
"""


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_schemathesis_against_freefree_serve_with_keys(redis_env, tmp_path):
    import subprocess
    import sys

    from tests.service.test_uploads import serve
    (tmp_path / "schemathesis.toml").write_text(_ST_CONFIG)
    with serve(redis_env, tmp_path / "srv", FREEFREE_API_KEYS="alice:fuzz-key-a,bob:fuzz-key-b",
               FREEFREE_MAX_UPLOAD_BYTES=1 << 20) as s:
        cmd = [sys.executable, "-m", "schemathesis.cli", "--config-file", str(tmp_path / "schemathesis.toml"), "run",
               s["url"] + "/openapi.json", "-H", "Authorization: Bearer fuzz-key-a", "--checks", "all",
               "--max-examples", "5", "--generation-deterministic", "--request-timeout", "20", "--max-time", "90"]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=360, cwd=tmp_path)
    report = out.stdout[-6000:] + out.stderr[-2000:]
    print(report)
    assert out.returncode == 0, report
    assert " passed" in out.stdout and "failed" not in out.stdout.split("SUMMARY")[-1], report
