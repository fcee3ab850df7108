"""Errors raised by the numerical core for bad input.

An :class:`InputError` always names the matrix, set or DOF at fault and what was expected; the CLI prints
it as one line and the service answers it with HTTP 422.
"""


class InputError(ValueError):
    """Bad model or spec input (shapes, sets, values). The message is meant for the user."""


class SolverError(RuntimeError):
    """A numerical solve that could not be completed (singular factor, no convergence)."""


def shown(value, limit: int = 120) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters with the length said: an error echoes what
    it refuses, and a hostile input may be megabytes long."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"
