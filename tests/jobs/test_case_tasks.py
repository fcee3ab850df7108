"""An analysis job's cases split over worker tasks (``case_tasks``; the cases kind of chunks), in process
on both backends: the shares cover the cases in order, the split run equals the one-task run after the
parts' reductions (two stages) and without them (one stage), every case's mode shapes are stored, a message
of a stage that has ended runs nothing, and the spec refuses a split it cannot make."""
from __future__ import annotations

import copy
from urllib.parse import quote

import numpy as np
import pytest
from pydantic import ValidationError

from freefree.shapes import decode
from jobs.chunks import cases_of_chunk
from jobs import tables as t
from jobs.execute import execute_chunk
from schemas.spec import parse_spec
from tests.jobs.test_reductions import run, same, stored_spec

pytestmark = pytest.mark.timeout(300)
PARTS = ("vehicle", "payload")


@pytest.mark.parametrize("n_cases,n", [(1, 1), (4, 2), (4, 4), (5, 2), (7, 3), (100, 7)])
def test_the_shares_cover_every_case_once_in_order(n_cases, n):
    shares = [list(cases_of_chunk(n_cases, i, n)) for i in range(n)]
    assert [j for share in shares for j in share] == list(range(n_cases))
    assert max(map(len, shares)) - min(map(len, shares)) <= 1 and all(shares)


def test_case_tasks_after_side_by_side_reductions_equal_one_task(store_factory, launcher, tmp_path):
    """Two stages: the parts reduced side by side, then the four cases in two tasks; the result (cases in spec
    order, the comparison block over all four) equals the one-task run, and a second job (nothing left to
    reduce) runs its cases in two tasks and reuses both reductions."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    one, _ = run(st, "bob", stored_spec(st, "bob", launcher, tmp_path), parallel=False)
    spec["case_tasks"] = 2
    split, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["kind"] == "cases" and rec["chunks"]["of"] == 2, rec["chunks"]
    assert [c["name"] for c in split["cases"]] == [c["name"] for c in one["cases"]]
    assert [split["substructures"][p]["reused"] for p in PARTS] == [False, False]
    assert split["provenance"]["case_tasks"] == 2
    same(split, one)
    again, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"]["kind"] == "cases" and rec["chunks"]["of"] == 2, rec["chunks"]
    assert [again["substructures"][p]["reused"] for p in PARTS] == [True, True]
    same(again, one)


def test_case_tasks_of_one_case_each_store_every_cases_shapes(store_factory, launcher, tmp_path):
    """One stage, one case a task, with mode shapes: each task stores its case's download under the case's
    place in the spec."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    spec["eigen"] = {**spec["eigen"], "shapes": {"modes": 5}}
    one, one_rec = run(st, "alice", copy.deepcopy(spec), parallel=False)      # keeps both reductions
    spec["case_tasks"] = 4
    split, rec = run(st, "alice", spec, parallel=True)
    assert rec["chunks"] == {**rec["chunks"], "kind": "cases", "of": 4, "done": [0, 1, 2, 3]}
    for i, (case, ref) in enumerate(zip(split["cases"], one["cases"])):
        assert case["shapes"].pop("download").endswith(f"case={quote(case['name'])}")
        ref["shapes"].pop("download")
        header, values = decode(st.shapes_path(rec["id"], i).read_bytes())
        ref_header, ref_values = decode(st.shapes_path(one_rec["id"], i).read_bytes())
        assert header["case"] == case["name"] and values.shape[0] == 5
        assert header == ref_header and np.array_equal(values, ref_values, equal_nan=True)
    same(split, one)


def test_one_part_left_to_reduce_is_reduced_once_before_the_case_tasks(store_factory, launcher, tmp_path,
                                                                       monkeypatch):
    """A job whose cases are split and one of whose parts is not kept yet reduces that part in a stage of its
    own (so that the case tasks do not each reduce it), then runs its case tasks."""
    from jobs import tables as t
    from jobs.reductions import Reductions
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    one, _ = run(st, "alice", spec, parallel=False)
    with st.db.writing() as conn:                    # the payload's reduction is forgotten, the vehicle's kept
        conn.execute(t.reductions.delete().where(t.reductions.c.key == one["substructures"]["payload"]["key"]))
    kept: list[str] = []
    real_put = Reductions.put
    monkeypatch.setattr(Reductions, "put", lambda self, owner, key, part, job_id: (kept.append(key),
                                                                                   real_put(self, owner, key, part,
                                                                                            job_id))[1])
    from jobs import lifecycle
    stages: list[tuple[str, str, int]] = []
    real_begin = lifecycle.begin_stage
    monkeypatch.setattr(lifecycle, "begin_stage", lambda store, jid, after, split: (
        stages.append((after.value, split.kind.value, split.n)), real_begin(store, jid, after, split))[1])
    split, rec = run(st, "alice", {**spec, "case_tasks": 2}, parallel=True)
    assert kept == [one["substructures"]["payload"]["key"]]
    assert stages == [("reductions", "cases", 2)]
    assert rec["chunks"]["kind"] == "cases" and rec["chunks"]["of"] == 2
    assert [split["substructures"][p]["reused"] for p in PARTS] == [True, False]
    same(split, one)


def test_a_chunk_of_an_ended_stage_changes_nothing(store_factory, launcher, tmp_path):
    """Once the reductions are done and the job's two case tasks recorded: a message of the reductions (a
    copy sent again, or the redelivery of the chunk that recorded the case stage and died before sending
    its messages) runs nothing and sends the case tasks not started; a message without its kind (an earlier
    release's) for a chunk the case stage does not hold is not claimed; and a reduction chunk that ends
    late marks nothing and overwrites no case task's partial result."""
    st = store_factory()
    spec = stored_spec(st, "alice", launcher, tmp_path)
    spec["substructures"].append({**copy.deepcopy(spec["substructures"][1]), "name": "payload2"})
    for case in spec["cases"]:
        case.pop("substructures", None)
    spec["case_tasks"] = 2
    from jobs.execute import execute
    jid = st.create_job("alice", spec)["id"]
    sent: list[tuple[int, int, str]] = []

    def send(job_id: str, i: int, n: int, kind: str) -> None:
        sent.append((i, n, kind))
    assert execute(st, jid, max_attempts=3, heartbeat_seconds=5, dispatch_chunk=send) == "running"
    assert sent == [(0, 3, "reductions"), (1, 3, "reductions"), (2, 3, "reductions")], sent
    for i, n, kind in list(sent):
        execute_chunk(st, jid, i, n, heartbeat_seconds=5, dispatch_chunk=send, kind=kind)
    assert sent[3:] == [(0, 2, "cases"), (1, 2, "cases")]
    before = st.get_job(jid)
    assert before["chunks"]["kind"] == "cases" and before["chunks"]["started"] == []
    del sent[:]                                      # as if the chunk that recorded the stage died here
    assert execute_chunk(st, jid, 1, 3, heartbeat_seconds=5, dispatch_chunk=send, kind="reductions") == "running"
    assert sent == [(0, 2, "cases"), (1, 2, "cases")]
    after = st.get_job(jid)["chunks"]
    assert {**after, "dispatched_at": None} == {**before["chunks"], "dispatched_at": None}
    assert execute_chunk(st, jid, 2, 3, heartbeat_seconds=5) == "running"
    assert st.get_job(jid)["chunks"] == after
    st.claim_chunk(jid, 0, "elsewhere/1", "elsewhere")          # both case tasks started (on live workers)
    st.claim_chunk(jid, 1, "elsewhere/2", "elsewhere")
    started = st.get_job(jid)["chunks"]
    assert execute_chunk(st, jid, 0, 3, heartbeat_seconds=5, dispatch_chunk=send, kind="reductions") == "running"
    assert len(sent) == 2 and st.get_job(jid)["chunks"] == started        # nothing sent, nothing changed
    with st.db.writing() as conn:                                        # those workers are gone
        conn.execute(t.chunks.delete().where(t.chunks.c.job_id == jid))
    # a reduction chunk that was still running when a second copy of it completed the stage ends now: its
    # partial result goes to a file of its own kind, and it marks nothing in the case stage
    st.put_partial(jid, 0, {"part": "payload2"}, "reductions")
    done = st.finish_chunk(jid, 0, "reductions")
    assert not done.last and st.get_job(jid)["chunks"] == after
    assert st.get_partial(jid, 0, "cases") is None
    for i, n, kind in sent:                           # the case tasks run and join as before
        status = execute_chunk(st, jid, i, n, heartbeat_seconds=5, kind=kind)
    assert status == "succeeded" and [c["name"] for c in st.get_result(jid)["cases"]] == \
        [c["name"] for c in spec["cases"]]
    assert not list(st.results.glob(f"{jid}.*chunk*.json"))      # every partial result, of both kinds, gone


def test_the_spec_refuses_a_split_it_cannot_make(launcher):
    import json
    spec = json.loads(launcher.read_text())
    assert parse_spec(spec).case_tasks == 1
    with pytest.raises(ValidationError, match=r"case_tasks = 5 is more than the job's 4 cases"):
        parse_spec({**spec, "case_tasks": 5})
    direct = {**spec, "case_tasks": 2, "frf": {**spec["frf"], "method": "direct", "chunks": 2,
                                               "damping": {"structural": 0.02}}}
    with pytest.raises(ValidationError, match="case_tasks and frf.chunks both split"):
        parse_spec(direct)
    no_cases = {k: v for k, v in spec.items() if k != "cases"}
    with pytest.raises(ValidationError, match="more than the job's 1 case;"):
        parse_spec({**no_cases, "case_tasks": 2})
