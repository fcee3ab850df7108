"""The ids a cancel revokes are the ids the chunk messages were sent with (worker.tasks, worker.celery_app)."""
from types import SimpleNamespace

import worker.celery_app as celery_app
from worker.tasks import _chunk_sender


class FakeApp:
    """Records the messages sent and the ids revoked, as a Celery app would take them."""

    def __init__(self):
        self.sent, self.revoked = [], []
        self.control = SimpleNamespace(revoke=lambda ids, **kw: self.revoked.extend(ids))

    def send_task(self, name, args=None, kwargs=None, queue=None, task_id=None, **kw):
        self.sent.append(task_id)


def test_a_cancel_revokes_the_job_and_the_chunks_of_its_stage(monkeypatch, tmp_path):
    app = FakeApp()
    dispatch = _chunk_sender(app, "q")
    for i in range(3):
        dispatch("job_1", i, 3, "reductions")
    dropped = []
    monkeypatch.setattr(celery_app, "STOP_GRACE_SECONDS", 0.0)
    monkeypatch.setattr(celery_app, "drop_unfinished_files", lambda store, rec: dropped.append(rec["id"]))
    rec = {"id": "job_1", "chunks": {"of": 3, "kind": "reductions", "started": [0, 1], "done": []}}
    celery_app.job_stopper(app)(None, rec)
    assert app.revoked == ["job_1"] + app.sent and len(set(app.sent)) == 3
    assert dropped == ["job_1"]
