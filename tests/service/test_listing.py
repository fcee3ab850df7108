"""Listing with a cursor: ``GET /v1/jobs?page_token=`` and ``GET /v1/matrices`` (newest first, total)."""
from __future__ import annotations

import pytest

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]


def _pages(c, path: str, key: str, **params) -> tuple[list[str], set[int]]:
    ids, totals, token = [], set(), None
    while True:
        r = c.get(path, params={**params, **({"page_token": token} if token else {})})
        assert r.status_code == 200, r.text
        body = r.json()
        ids += [x["id"] for x in body[key]]
        totals.add(body["total"])
        token = body["next_page_token"]
        if token is None:
            return ids, totals


def test_jobs_and_matrices_page_by_cursor_newest_first_with_total(make_client, tmp_path):
    c = make_client(queue="idle", database_url=None)
    st = c.app.state.store
    jobs = [st.create_job("local", {"name": f"j{i}"})["id"] for i in range(7)]
    st.update_job(jobs[2], lambda r: r.update(status="running"))
    ids, totals = _pages(c, "/v1/jobs", "jobs", limit=3)
    mine = [j for j in ids if j in jobs]
    assert mine == jobs[::-1] and len(ids) == len(set(ids)) and len(totals) == 1
    ids, totals = _pages(c, "/v1/jobs", "jobs", limit=1, status="running")
    assert jobs[2] in ids and totals == {len(ids)}
    (tmp_path / "d.csv").write_text("grid,component,x,y,z\n1,2,0,0,0\n")
    made = []
    for _ in range(3):
        with open(tmp_path / "d.csv", "rb") as f:
            made.append(c.post("/v1/matrices", files={"file": ("d.csv", f)}).json()["matrices"][0]["id"])
    ids, totals = _pages(c, "/v1/matrices", "matrices", limit=2)
    assert [m for m in ids if m in made] == made[::-1] and totals == {len(ids)}
    r = c.get("/v1/jobs", params={"page_token": "not-a-token"})
    assert r.status_code == 422 and "page_token" in r.json()["message"]
    assert c.get("/v1/matrices", params={"page_token": "eyJ4Ijox"}).status_code == 422
