import numpy as np
import pytest

from freefree.analysis import Model
from freefree.builders.beam2d import planar_beam


@pytest.fixture
def paper_beam():
    """docs/method.md section 8: 1 m, 10 elements, 10 kg/m, EI = 1000, 2000 N dead compression."""
    return planar_beam(n_elements=10, length=1.0, mass_per_length=10.0, EI=1000.0, compression=2000.0)


@pytest.fixture
def paper_model(paper_beam):
    b = paper_beam
    return Model(b.dofs, b.mass, b.stiffness, {"dead": b.geometric_stiffness["dead"]}, b.follower_correction)


def hz(case_result):
    return np.array([m["frequency_hz"] for m in case_result["modes"]])


# -- the record database: SQLite in the data directory, and the machine's PostgreSQL -------------------
PG_BASE = "postgresql+psycopg://postgres@127.0.0.1:5432/" + __import__("os").environ.get("FREEFREE_TEST_PG_DB",
                                                                                          "freefree_test")


def postgres_up() -> bool:
    import socket
    try:
        with socket.create_connection(("127.0.0.1", 5432), timeout=1):
            return True
    except OSError:
        return False


def _pg(sql: str) -> None:
    import sqlalchemy as sa
    engine = sa.create_engine(PG_BASE)
    with engine.begin() as conn:
        conn.exec_driver_sql(sql)
    engine.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request):
    """None (the SQLite default) or a fresh PostgreSQL schema; the PostgreSQL case skips without one."""
    if request.param == "sqlite":
        yield None
        return
    if not postgres_up():
        pytest.skip("no PostgreSQL on 127.0.0.1:5432")
    import uuid
    schema = f"t_{uuid.uuid4().hex[:12]}"          # the test's records in a schema of their own
    _pg(f"CREATE SCHEMA {schema}")
    yield f"{PG_BASE}?options=-csearch_path%3D{schema}"
    from jobs.db import close_all
    close_all()
    _pg(f"DROP SCHEMA {schema} CASCADE")


@pytest.fixture
def store_factory(tmp_path, database_url):
    """Stores on one data directory and one database (per backend)."""
    from jobs.store import Store
    return lambda: Store(tmp_path / "data", database_url)


@pytest.fixture(scope="module")
def receiver():
    """A webhook receiver on 127.0.0.1 (:class:`tests.webhook_receiver.Receiver`) for a module's tests."""
    from tests.webhook_receiver import Receiver
    r = Receiver()
    yield r
    r.server.shutdown()
