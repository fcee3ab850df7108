"""The store lives in :mod:`jobs.store` (records in SQL, bytes in files)."""
from jobs.store import (ACTIVE, ID_RE, TERMINAL, Store, atomic_write_bytes, atomic_write_json,  # noqa: F401
                        new_id, now, parse_time, valid_id)
