"""The states of a job (a ``str`` enum: records and the API keep the plain values)."""
from __future__ import annotations

import enum


class JobStatus(str, enum.Enum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    def __str__(self) -> str:
        return self.value


TERMINAL = (JobStatus.SUCCEEDED.value, JobStatus.FAILED.value, JobStatus.CANCELLED.value)
ACTIVE = (JobStatus.QUEUED.value, JobStatus.RUNNING.value)
STORING_TYPES = ("reduce", "liquid")      # job types whose results are new stored matrices


class Outbox(str, enum.Enum):
    """Where a queued job's Celery message stands: recorded with the job (pending), then sent."""
    PENDING = "pending"
    SENT = "sent"


STATUS_FIELDS = ("id", "name", "status", "progress", "error", "created_at", "started_at", "finished_at", "attempts",
                 "expired_at")


def status_record(rec: dict) -> dict:
    """A job's status record: what ``GET /v1/jobs/{id}`` answers and what its webhook POSTs."""
    out = {k: rec.get(k) for k in STATUS_FIELDS}
    out["notifications"] = list(rec.get("notifications") or [])
    return out
