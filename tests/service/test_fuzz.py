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
