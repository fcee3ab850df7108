"""Settings of the service and its workers: environment variables with the prefix ``FREEFREE_``.

An empty value means unset (``FREEFREE_BROKER_URL=`` selects the embedded filesystem broker).
No web or Celery imports here: the Celery worker, the API and the CLI read the same settings.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Literal, Optional

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from freefree.formats.limits import MEMORY_FRACTION, physical_memory_bytes


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FREEFREE_", env_ignore_empty=True, extra="ignore")

    broker_url: Optional[str] = Field(None, description="e.g. redis://127.0.0.1:6379/0; unset: embedded "
                                      "filesystem:// broker under the data directory")
    result_backend: Optional[str] = Field(None, description="Celery result backend; unset: "
                                          "db+sqlite:///<data_dir>/celery-results.sqlite")
    api_keys: Optional[str] = Field(None, description="comma list of 'principal:key' or bare keys; unset: "
                                    "no auth, principal 'local', loopback only")
    data_dir: Path = Field(Path("data"), description="store shared by the API and the workers")
    database_url: Optional[str] = Field(None, description="the job records' database, e.g. postgresql+psycopg://"
                                        "user@host/db (shared by API processes and workers on several hosts); "
                                        "unset: a SQLite file (WAL) in the data directory")
    queue: str = Field("freefree", description="Celery queue name")
    max_upload_bytes: int = Field(4 * 1024 ** 3, gt=0)
    max_entries: int = Field(2_000_000_000, gt=0, description="stored entries accepted in one matrix")
    max_matrix_bytes: int = Field(default_factory=lambda: physical_memory_bytes() // MEMORY_FRACTION, gt=0,
                                  description="memory an upload's reader may use, checked against what the file "
                                  "declares before it allocates (413 over it); default a quarter of "
                                  "physical memory")
    max_spec_bytes: int = Field(4 * 1024 ** 2, gt=0, description="JSON request bodies (job specs) larger than "
                                "this are refused with 413 while they are read")
    max_frequencies: int = Field(10_000, gt=0, description="frequency points of one FRF (the grid after "
                                 "clustering too)")
    max_concurrent_jobs: int = Field(0, ge=0, description="queued+running jobs per principal (0: no limit)")
    max_stored_bytes: int = Field(0, ge=0, description="stored matrix bytes per principal (0: no limit)")
    job_soft_time_limit: int = Field(6 * 3600, gt=0, description="seconds; the job fails with time_limit")
    job_time_limit: int = Field(6 * 3600 + 300, gt=0, description="hard limit (seconds): the worker child "
                                "is killed")
    max_attempts: int = Field(3, ge=1, description="deliveries of one job before it is failed (a job that "
                              "kills its worker repeatedly)")
    heartbeat_seconds: float = Field(10.0, gt=0)
    stale_after_seconds: float = Field(120.0, gt=0, description="a running job whose heartbeat is older "
                                       "than this has lost its worker")
    chunk_wait_seconds: float = Field(1800.0, gt=0, description="a job whose chunks have not all started "
                                      "this long after they were sent has them sent again (a lost message); "
                                      "a chunk already done is not run twice")
    resend_after_seconds: float = Field(600.0, gt=0, description="a queued job whose message was sent this "
                                        "long ago and that has not started is sent again (a broker restarted "
                                        "without persistence lost it); a second message never runs a job twice")
    partial_upload_seconds: float = Field(3600.0, gt=0, description="a partial upload untouched this long "
                                          "(its API process died mid-upload) is removed by the sweeper and at "
                                          "start-up")
    sweep_seconds: float = Field(0.0, ge=0, description="how often the API looks for running jobs whose "
                                 "heartbeat is stale (0: stale_after_seconds / 4, at most 30 s)")
    inspect_timeout_seconds: float = Field(900.0, gt=0, description="an upload's inspector process (parse, "
                                           "metadata, OP4 extraction) is killed after this")
    inspect_mode: Literal["fork", "exec"] = Field("fork", description="fork: uploads are inspected in "
                                                  "children of a preloaded forkserver; exec: in a fresh "
                                                  "'python -m jobs.inspect' process each")
    max_concurrent_inspections: int = Field(2, ge=1, description="uploads parsed at once by one API process")
    retry_after_seconds: int = Field(2, ge=1)
    retention_days: Optional[float] = Field(None, gt=0, description="days a finished job keeps its results "
                                            "(then they are deleted and the record marked expired: 410 Gone), "
                                            "as many again before its record goes; uploaded matrices older "
                                            "than this that no live job references are deleted too (unset: "
                                            "everything is kept)")
    webhook_secrets: Optional[str] = Field(None, description="comma list of 'principal:secret': the key each "
                                           "principal's webhooks are signed with (HMAC-SHA256); a job naming "
                                           "notify is refused when its principal has none")
    webhook_allow: Optional[str] = Field(None, description="comma list of 'host' or 'host:port' that webhooks "
                                         "may be sent to (unset: none; a spec naming another host is refused)")
    webhook_retry_seconds: float = Field(3600.0, gt=0, description="a webhook not answered with 2xx is tried "
                                         "again (with backoff) for this long after the job ended, then given up")
    webhook_backoff_seconds: float = Field(5.0, gt=0, description="the wait after a webhook's first failed "
                                           "delivery; doubled after each further one (at most 10 minutes)")
    webhook_timeout_seconds: float = Field(10.0, gt=0, description="connect and read timeout of one delivery")
    worker_threads: int = Field(1, ge=1, description="BLAS, MKL and OpenMP threads of each worker pool process "
                                "(scale out by pool processes and workers, one per core; more threads can pay only "
                                "for a large model on a host with cores to spare)")

    @property
    def sweep_interval(self) -> float:
        return self.sweep_seconds or min(30.0, self.stale_after_seconds / 4)

    # -- derived -------------------------------------------------------------------------------
    @property
    def embedded(self) -> bool:
        return not self.broker_url

    @property
    def data_path(self) -> Path:
        return Path(self.data_dir).resolve()

    def store(self):
        """The store these settings name (records in ``database_url``, bytes in ``data_dir``)."""
        from jobs.store import Store
        return Store(self.data_path, self.database_url)

    def key_table(self) -> dict[str, str]:
        """sha256(key) -> principal. Bare keys get the principal 'key-<first 12 hex of the hash>'."""
        table: dict[str, str] = {}
        for item in (self.api_keys or "").split(","):
            item = item.strip()
            if not item:
                continue
            principal, sep, key = item.partition(":")
            if not sep:
                key, principal = item, ""
            key, principal = key.strip(), principal.strip()
            if not key:
                continue
            h = hash_key(key)
            table[h] = principal or f"key-{h[:12]}"
        return table

    def webhook_secret_table(self) -> dict[str, str]:
        """principal -> webhook secret."""
        table = {}
        for item in (self.webhook_secrets or "").split(","):
            principal, sep, secret = item.strip().partition(":")
            if sep and principal.strip() and secret.strip():
                table[principal.strip()] = secret.strip()
        return table

    def webhook_hosts(self) -> frozenset[str]:
        """The allowed 'host' and 'host:port' entries, lower case."""
        return frozenset(h.strip().lower() for h in (self.webhook_allow or "").split(",") if h.strip())


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
