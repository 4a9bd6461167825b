"""Known user-facing errors and the one top-level handler every command-line entry point uses.

A known error (bad config key, unreadable or corrupt file, missing view, ...) is a problem with the
user's input: the command prints one line, `error: <file or key>: <what>`, and exits with status 2.
Anything else is a bug in this project and keeps its full traceback.
"""
from __future__ import annotations

import contextlib
import functools
import sys


class UserError(ValueError):
    """A problem with the user's input, reported as one line that names the file or key."""


def one_line(exc: BaseException) -> str:
    """The exception's message folded onto one line."""
    return " ".join(str(exc).split()) or type(exc).__name__


def cli_entry(fn):
    """Wrap a `main(argv=None)` so that known errors print one line and exit 2, and warnings (a
    documented fallback taken: dropped NaN rows, a shard simulated again) print as one line each."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_line_warnings():
            try:
                return fn(*args, **kwargs)
            except UserError as e:
                print(f"error: {one_line(e)}", file=sys.stderr)
                sys.exit(2)

    return wrapper


@contextlib.contextmanager
def one_line_warnings():
    """Within: a warning prints as `warning: <message>` (one line) instead of Python's two lines
    naming the source line of this project that raised it; restored afterwards."""
    import warnings

    before = warnings.formatwarning
    warnings.formatwarning = lambda message, category, *rest, **kw: f"warning: {one_line(message)}\n"
    try:
        yield
    finally:
        warnings.formatwarning = before
