"""Hostile input against a real ``freefree serve``: allocation bombs (413 naming the declared size, the limit
and the setting, answered at once), non-finite numbers (422 naming the field, the connection and the
Idempotency-Key still usable), oversized JSON bodies (413 while reading, the API's memory flat), and the
small leaks (no server path in errors, no broker address in /readyz, grid ids positive)."""
from __future__ import annotations

import io
import json
import socket
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.formats.bombs import npy_header, zip_bomb
from tests.service.test_api import upload_spec
from tests.service.test_uploads import post_file, serve, vm_hwm_kib

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

MiB = 1024 ** 2
LIMIT = 128 * MiB
HUGE = 67_108_863


@pytest.fixture(scope="module")
def server(redis_env, tmp_path_factory):
    with serve(redis_env, tmp_path_factory.mktemp("hostile"), FREEFREE_MAX_MATRIX_BYTES=LIMIT) as s:
        yield s


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def bombs(folder: Path) -> dict[str, Path]:
    dense = zip_bomb(folder / "dense.npz", {"arr_0.npy": (npy_header((16384, 8192)), 16384 * 8192 * 8)})
    sparse = zip_bomb(folder / "sparse.npz", {
        "data.npy": (_npy([1.0]), 0), "indices.npy": (_npy(np.array([0], np.int32)), 0),
        "indptr.npy": (npy_header((HUGE + 1,), "<i4"), (HUGE + 1) * 4),
        "shape.npy": (_npy(np.array([HUGE, HUGE])), 0), "format.npy": (_npy(np.array(b"csr")), 0)})
    mtx = folder / "wide.mtx"
    mtx.write_bytes(b"%%MatrixMarket matrix coordinate real general\n100000000 100000000 1\n1 1 1.0\n")
    op4 = folder / "huge.op4"
    op4.write_text("   20000   20000       2       2HUGE     1P,5E16.9\n       1       1       1\n"
                   " 1.000000000E+00\n   20001       1       1\n 1.000000000E+00\n")
    return {"dense.npz": dense, "sparse.npz": sparse, "wide.mtx": mtx, "huge.op4": op4}


def test_allocation_bombs_are_413_at_once(server, tmp_path):
    for name, path in bombs(tmp_path).items():
        assert path.stat().st_size < 3 * MiB, name
        t0 = time.monotonic()
        r = post_file(server["url"], path)
        took = time.monotonic() - t0
        assert r.status_code == 413, (name, r.text)
        body = r.json()
        msg = body["message"]
        assert body["code"] == "too_large" and name in msg, (name, msg)
        assert f"limit of {LIMIT:,} bytes" in msg and "FREEFREE_MAX_MATRIX_BYTES" in msg, (name, msg)
        assert "needs" in msg and str(server["root"]) not in msg, (name, msg)
        assert took < 10, f"{name}: answered after {took:.1f} s"
    assert not list((server["root"] / "data" / "uploads").iterdir())


def test_errors_name_the_upload_not_a_server_path(server, tmp_path):
    bad = tmp_path / "model.op4"
    bad.write_text("       2       2       1       2KAAX     1P,5E16.9\n       1       1       2\n")
    r = post_file(server["url"], bad)
    assert r.status_code == 422, r.text
    assert "OP4 file 'model.op4'" in r.json()["message"] and "/" not in r.json()["message"], r.text
    dofs = tmp_path / "dofs.csv"
    dofs.write_text("grid,component,x,y,z\n1,1,0,0,0\n-1,2,0,0,0\n")
    r = post_file(server["url"], dofs)
    assert r.status_code == 422 and "dofs.csv line 3: grid id -1 is not a grid id" in r.json()["message"], r.text


def non_finite_matrices(folder: Path) -> dict[str, tuple[Path, str]]:
    """Files whose values are not all finite numbers, each with the entry its 422 must name."""
    import scipy.sparse as sp
    out = {}
    mtx = folder / "e400.mtx"
    mtx.write_text("%%MatrixMarket matrix coordinate real general\n2 2 2\n1 1 1.0\n2 1 1e400\n")
    out["mtx"] = (mtx, "contains Inf at row 2, column 1")
    npy = folder / "inf.npy"
    npy.write_bytes(_npy([[1.0, 0.0, 0.0], [0.0, 1.0, np.inf], [0.0, 0.0, 1.0]]))
    out["npy"] = (npy, "contains Inf at row 2, column 3")
    npz = folder / "nan.npz"
    sp.save_npz(npz, sp.csr_matrix(([1.0, np.nan, 2.0], ([0, 1, 2], [0, 2, 2])), shape=(3, 3)))
    out["npz"] = (npz, "contains NaN at row 2, column 3")
    twice = folder / "twice.npz"                     # one entry given twice: its sum overflows
    sp.save_npz(twice, sp.csr_matrix((np.array([1e308, 1e308]), np.array([0, 0]), np.array([0, 2, 2])),
                                     shape=(2, 2)), compressed=False)
    out["npz, duplicates"] = (twice, "contains Inf at row 1, column 1")
    op4 = folder / "nan.op4"
    op4.write_text("       2       2       1       2KAA     1P,5E16.9\n       1       1       2\n"
                   " 1.000000000E+00             NaN\n       2       1       2\n"
                   " 0.000000000E+00 1.000000000E+00\n       3       1       1\n 1.000000000E+00\n")
    out["op4"] = (op4, "contains NaN at row 2, column 1")
    return out


def test_non_finite_matrix_entries_are_422_naming_the_entry_and_leave_nothing_stored(server, tmp_path):
    stored = Path(server["root"]) / "data" / "matrices"
    before = set(stored.iterdir()) if stored.is_dir() else set()
    for fmt, (path, where) in non_finite_matrices(tmp_path).items():
        r = post_file(server["url"], path)
        assert r.status_code == 422 and where in r.json()["message"], (fmt, r.text)
    assert (set(stored.iterdir()) if stored.is_dir() else set()) == before


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_numbers_are_422_naming_the_field(server, beam_spec, value):
    with httpx.Client(base_url=server["url"], timeout=30) as c:
        spec = upload_spec(c, beam_spec)
        spec["erd"]["point"] = ["@", 0, 0]
        body = json.dumps(spec).replace('"@"', value)
        key = {"Idempotency-Key": f"finite-{value}", "content-type": "application/json"}
        r = c.post("/v1/jobs", content=body, headers=key)
        assert r.status_code == 422, r.text
        assert r.json()["message"].startswith("erd.point.0: Input should be a finite number"), r.text
        # the same keep-alive connection answers the next request, and the key was never claimed
        spec["erd"]["point"] = [0, 0, 0]
        r = c.post("/v1/jobs", json=spec, headers=key)
        assert r.status_code == 202, r.text
        assert c.get(f"/v1/jobs/{r.json()['id']}").status_code == 200
        assert c.post("/v1/jobs", json=spec, headers=key).json()["id"] == r.json()["id"]


def _raw_post(url: str, head: bytes, chunks) -> tuple[int, bytes]:
    """POST over a plain socket, sending ``chunks`` until the server answers; (status, body)."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=30) as s:
        s.sendall(head)
        try:
            for chunk in chunks:
                s.sendall(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass                                  # the server answered and closed: read its answer
        data = b""
        try:
            while b"\r\n\r\n" not in data or len(data) < data.index(b"\r\n\r\n") + 4 + 60:
                block = s.recv(65536)
                if not block:
                    break
                data += block
        except ConnectionResetError:
            pass
    status = int(data.split(b" ", 2)[1])
    return status, data.split(b"\r\n\r\n", 1)[1]


def test_100_mb_json_bodies_are_413_while_reading(server):
    url = server["url"]
    before = vm_hwm_kib(server["pid"])
    block = b" " * MiB
    t0 = time.monotonic()
    # Content-Length says 100 MB: refused before the body is read
    status, body = _raw_post(url, b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                                  b"Content-Length: 100000000\r\n\r\n", [block])
    assert status == 413 and b"FREEFREE_MAX_SPEC_BYTES" in body, body
    # chunked, no length: counted while it arrives, refused past 4 MiB
    head = b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
    chunk = b"%x\r\n" % len(block) + block + b"\r\n"
    status, body = _raw_post(url, head, (chunk for _ in range(100)))
    assert status == 413 and b"4,194,304 bytes (FREEFREE_MAX_SPEC_BYTES)" in body, body
    took = time.monotonic() - t0
    after = vm_hwm_kib(server["pid"])
    print(f"100 MB bodies: 413 in {took:.2f} s, API VmHWM {before / 1024:.0f} -> {after / 1024:.0f} MiB")
    assert after - before < 20 * 1024, f"API peak RSS grew {before / 1024:.0f} -> {after / 1024:.0f} MiB"
    assert httpx.get(url + "/healthz", timeout=5).status_code == 200


def test_readyz_names_the_dependency_down_not_its_address(redis_env, tmp_path):
    from fastapi.testclient import TestClient

    from service.main import create_app
    from tests.service.conftest import free_port
    from jobs.settings import Settings
    port = free_port()
    app = create_app(Settings(_env_file=None, broker_url=f"redis://127.0.0.1:{port}/0", data_dir=tmp_path))
    with TestClient(app) as c:
        r = c.get("/readyz")
    assert r.status_code == 503, r.text
    body = r.json()
    assert body["checks"] == {"store": "ok", "broker": "unavailable"}, body
    assert body["message"] == "broker unavailable (see the server log)", body
    assert str(port) not in r.text and "127.0.0.1" not in r.text, r.text


def test_openapi_declares_the_answers_and_405_has_allow(make_client):
    c = make_client()
    paths = c.get("/openapi.json").json()["paths"]
    assert {"400", "413", "422"} <= set(paths["/v1/jobs"]["post"]["responses"])
    assert {"400", "413", "415", "422"} <= set(paths["/v1/matrices"]["post"]["responses"])
    assert "503" in paths["/readyz"]["get"]["responses"]
    r = c.put("/v1/jobs")
    assert r.status_code == 405 and r.headers["allow"] == "GET, POST", (r.status_code, r.headers)
    assert r.json() == {"code": "method_not_allowed", "message": "PUT is not allowed on /v1/jobs; allowed: "
                                                                 "GET, POST"}
