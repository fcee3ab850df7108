"""A small Python client of the freefree service (``freefree serve``): upload, submit, wait, fetch.

It is a top-level package, not ``freefree.client``: ``freefree/`` is the numerics and must stay free of web
imports (its layer test forbids them), while this client needs httpx and speaks the REST API.

::

    from freefree_client import Client
    with Client("http://127.0.0.1:8000") as c:
        spec = c.upload_spec("examples/beam_benchmark_1.json")    # local paths -> uploaded ids
        job = c.submit(spec)                                      # with an Idempotency-Key
        job = c.wait(job["id"])                                   # events stream, else long-poll
        result = c.result(job["id"])

Uploads skip a file already stored by the caller (same sha256, found by paging ``GET /v1/matrices``).
Every request is retried on a connection error and on 503 (waiting what its ``Retry-After`` says); a
submission keeps one Idempotency-Key across its retries, so a retry never makes a second job.
"""
from __future__ import annotations

import hashlib
import json
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator, Optional

import httpx

__all__ = ["Client", "ClientError", "TERMINAL"]

TERMINAL = ("succeeded", "failed", "cancelled")


class ClientError(RuntimeError):
    """An answer of 4xx/5xx that retrying does not help: ``status``, ``code`` and ``message`` from the body."""

    def __init__(self, what: str, status: int, code: Optional[str], message: str):
        super().__init__(f"{what}: HTTP {status} {code}: {message}")
        self.status, self.code, self.message = status, code, message


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _slot(spec: dict, key: str) -> tuple[dict, str]:
    """The dict and field that hold the reference named ``key`` by ``JobSpec.references()``
    (``model.mass``, ``model.geometric_stiffness.dead``, ``substructures[payload].stiffness``,
    ``frf.outputs[iface].otm``)."""
    if key.startswith("frf.outputs["):
        name = key[len("frf.outputs["):-len("].otm")]
        return next(o for o in spec["frf"]["outputs"] if o["name"] == name), "otm"
    holder = spec
    if key.startswith("substructures["):
        name, _, key = key[len("substructures["):].partition("].")
        holder = next(s for s in spec["substructures"] if s["name"] == name)
    parts = key.split(".")
    for p in parts[:-1]:
        holder = holder[p]
    return holder, parts[-1]


class Client:
    """The service at ``server`` (``api_key``: sent as ``Authorization: Bearer``). ``retries``: how many times a
    request is sent again after a connection error or a 503; ``transport``: an httpx transport (tests)."""

    def __init__(self, server: str, api_key: Optional[str] = None, *, retries: int = 5, backoff: float = 0.5,
                 timeout: float = 60.0, transport: Optional[httpx.BaseTransport] = None,
                 log: Optional[Callable[[str], None]] = None):
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.http = httpx.Client(base_url=server.rstrip("/"), headers=headers, transport=transport,
                                 timeout=httpx.Timeout(timeout, read=600))
        self.retries, self.backoff = retries, backoff
        self.log = log or (lambda msg: None)
        self._stored: Optional[dict[str, list[dict]]] = None

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- requests ------------------------------------------------------------------------------------
    def _wait_before(self, attempt: int, resp: Optional[httpx.Response]) -> float:
        if resp is not None:
            try:
                return min(60.0, max(0.0, float(resp.headers.get("Retry-After", ""))))
            except ValueError:
                pass
        return min(30.0, self.backoff * 2.0 ** attempt)

    def request(self, method: str, path: str, what: str = "request", *, files: Optional[Callable[[], dict]] = None,
                **kw) -> httpx.Response:
        """Send a request, again after a connection error or a 503 (``files``: a callable that opens the
        upload anew for each try); raise :class:`ClientError` for any other 4xx/5xx."""
        for attempt in range(self.retries + 1):
            resp = None
            try:
                if files is not None:
                    with files() as opened:
                        resp = self.http.request(method, path, files=opened, **kw)
                else:
                    resp = self.http.request(method, path, **kw)
            except httpx.TransportError as exc:
                if attempt == self.retries:
                    raise
                self.log(f"{what}: {type(exc).__name__}; trying again")
            else:
                if resp.status_code != 503 or attempt == self.retries:
                    return self._checked(resp, what)
                self.log(f"{what}: 503; trying again")
            time.sleep(self._wait_before(attempt, resp))
        raise AssertionError("unreachable")

    @staticmethod
    def _checked(resp: httpx.Response, what: str) -> httpx.Response:
        if resp.status_code >= 400:
            try:
                body = resp.json()
                code, msg = body.get("code"), body.get("message")
            except ValueError:
                code, msg = None, resp.text[:300]
            raise ClientError(what, resp.status_code, code, str(msg))
        return resp

    # -- matrices --------------------------------------------------------------------------------------
    def matrices(self) -> Iterator[dict]:
        """Every matrix the caller has stored, newest first (all pages)."""
        token = None
        while True:
            params = {"limit": 1000, **({"page_token": token} if token else {})}
            page = self.request("GET", "/v1/matrices", "listing of matrices", params=params).json()
            yield from page["matrices"]
            token = page.get("next_page_token")
            if not token:
                return

    def stored_by_sha256(self, refresh: bool = False) -> dict[str, list[dict]]:
        """sha256 of an uploaded file -> the matrices it gave (newest upload of each name)."""
        if self._stored is None or refresh:
            table: dict[str, dict[str, dict]] = {}
            for m in self.matrices():
                if m.get("sha256"):
                    table.setdefault(m["sha256"], {}).setdefault(m["name"], m)   # newest first: keep the first
            self._stored = {sha: list(by_name.values()) for sha, by_name in table.items()}
        return self._stored

    def upload(self, path: str | Path) -> list[dict]:
        """Upload a matrix file (.mtx, .npy, .npz, .csv, .op4) unless the caller stored it already (same
        sha256); the matrices it holds, each with its ``id``."""
        p = Path(path)
        sha = sha256_of(p)
        have = self.stored_by_sha256().get(sha)
        if have:
            self.log(f"stored already {p.name}: " + ", ".join(f"{m['name']} {m['id']}" for m in have))
            return have

        class _Open:
            def __enter__(self):
                self.f = open(p, "rb")
                return {"file": (p.name, self.f)}

            def __exit__(self, *exc):
                self.f.close()
        mats = self.request("POST", "/v1/matrices", f"upload of {p}", files=_Open).json()["matrices"]
        self._stored[sha] = mats
        self.log(f"uploaded {p.name}: " + ", ".join(f"{m['name']} {m['id']}" for m in mats))
        return mats

    def upload_spec(self, spec_path: str | Path) -> dict:
        """A spec file whose inputs are local paths, with each input uploaded (or found stored) and named
        by id instead: what ``POST /v1/jobs`` takes."""
        from schemas.spec import parse_spec
        path = Path(spec_path)
        spec = json.loads(path.read_text())
        return self.resolve_paths(spec, parse_spec(spec).references(), path.resolve().parent)

    def resolve_paths(self, spec: dict, references, base: Path) -> dict:
        """Replace every ``{"path": ...}`` reference (``references``: the labels of ``JobSpec.references()``)
        by the ``{"id": ...}`` of its upload; relative paths are under ``base``."""
        for label in references:
            holder, key = _slot(spec, label)
            ref = holder[key]
            if ref.get("path") is None:
                continue
            p = Path(ref["path"])
            p = p if p.is_absolute() else base / p
            if not p.is_file():
                raise FileNotFoundError(f"{label}: {p} not found")
            mats, name = self.upload(p), ref.get("name")
            if name:
                chosen = [m for m in mats if name.lower() in (m["name"].lower(), (m.get("op4_name") or "").lower())]
            else:
                chosen = mats if len(mats) == 1 else []
            if not chosen:
                raise ValueError(f"{label}: {p.name} holds {[m['name'] for m in mats]}; "
                                 + (f"none is named {name!r}" if name else "name one"))
            holder[key] = {"id": chosen[0]["id"]}
        return spec

    # -- jobs ------------------------------------------------------------------------------------------
    def submit(self, spec: dict, idempotency_key: Optional[str] = None) -> dict:
        """Submit a spec (inputs by id); the job's status record. One Idempotency-Key (``idempotency_key``, or
        a fresh one) for every retry: the same key twice gives one job."""
        key = idempotency_key or uuid.uuid4().hex
        return self.request("POST", "/v1/jobs", "submission", json=spec, headers={"Idempotency-Key": key}).json()

    def job(self, job_id: str, wait: float = 0.0) -> dict:
        params = {"wait": wait} if wait else None
        return self.request("GET", f"/v1/jobs/{job_id}", "status", params=params).json()

    def _events(self, job_id: str) -> Iterator[dict]:
        with self.http.stream("GET", f"/v1/jobs/{job_id}/events", headers={"Accept": "text/event-stream"}) as r:
            if r.status_code != 200 or not r.headers.get("content-type", "").startswith("text/event-stream"):
                raise LookupError(f"no event stream (HTTP {r.status_code})")
            for line in r.iter_lines():
                if line.startswith("data:"):
                    yield json.loads(line[5:])
                elif line.startswith(":"):
                    yield None                      # a keep-alive: the caller may check its deadline

    def wait(self, job_id: str, timeout: Optional[float] = None, on_update: Optional[Callable[[dict], None]] = None,
             events: bool = True) -> dict:
        """The job's status record once it has ended: from its event stream, or (no stream, or it broke) by
        long-polling ``GET /v1/jobs/{id}?wait=30``. ``on_update`` sees every record on the way."""
        t0 = time.monotonic()
        if events:
            try:
                for event in self._events(job_id):
                    if event is None and timeout is not None and time.monotonic() - t0 > timeout:
                        raise TimeoutError(f"job {job_id} still not finished after {timeout} s")
                    if event is None:
                        continue
                    job = event
                    if on_update:
                        on_update(job)
                    if job["status"] in TERMINAL:
                        return job
                    if timeout is not None and time.monotonic() - t0 > timeout:
                        raise TimeoutError(f"job {job_id} still {job['status']} after {timeout} s")
            except (LookupError, httpx.HTTPError, ValueError) as exc:
                self.log(f"job {job_id}: events unavailable ({type(exc).__name__}); long-polling")
        while True:
            left = 30.0 if timeout is None else max(0.0, min(30.0, timeout - (time.monotonic() - t0)))
            job = self.job(job_id, wait=left or 0.0)
            if on_update:
                on_update(job)
            if job["status"] in TERMINAL:
                return job
            if timeout is not None and time.monotonic() - t0 > timeout:
                raise TimeoutError(f"job {job_id} still {job['status']} after {timeout} s")

    def result(self, job_id: str) -> dict:
        return self.request("GET", f"/v1/jobs/{job_id}/result", "result").json()

    def frf_csv(self, job_id: str, output: str, case: Optional[str] = None) -> str:
        """One FRF curve as CSV (frequency, real, imag, magnitude, phase)."""
        params = {"case": case} if case is not None else None
        return self.request("GET", f"/v1/jobs/{job_id}/frf/{output}.csv", "FRF CSV", params=params).text

    def cancel(self, job_id: str) -> dict:
        return self.request("POST", f"/v1/jobs/{job_id}/cancel", "cancel").json()
