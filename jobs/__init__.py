"""The jobs layer: job records and their store, lifecycle rules and settings, shared by the HTTP service,
the Celery workers and the CLI. Imports neither FastAPI nor Celery."""
