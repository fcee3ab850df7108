"""freefree's store: exclusive creation of job records and idempotency bindings (no Redis needed)."""
import threading

from jobs.store import new_id


def test_a_job_record_is_created_once_even_by_racing_requests(store_factory):
    """Eight submissions racing for one Idempotency-Key: exactly one creates (and so enqueues) the job, and
    the key is bound to it in the same transaction; the others see that binding."""
    st = store_factory()
    results, errors = [], []
    barrier = threading.Barrier(8)

    def submit(k):
        barrier.wait()
        try:
            results.append(st.create_job_once("alice", {"name": f"attempt {k}"}, new_id("job"),
                                              idempotency=("key-1", "h")))
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)
    threads = [threading.Thread(target=submit, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    created = [rec for rec, made in results if made]
    assert len(created) == 1
    assert st.idempotent_job("alice", "key-1") == {"job_id": created[0]["id"], "spec_sha256": "h"}
    assert st.get_job(created[0]["id"])["spec"] == created[0]["spec"]
    assert st.list_jobs("alice")[1] == 1
