"""The settings live in :mod:`jobs.settings` (shared by the API, the workers and the CLI)."""
from jobs.settings import Settings, get_settings, hash_key  # noqa: F401
