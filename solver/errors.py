"""Errors a user can act on, each with the exit code the CLI returns."""

import reprlib

#: echoed values (and keys) are cut to about this many characters, with an
#: ellipsis and the full length, so that a hostile input (a 5 MB string, an
#: expanded YAML alias bomb) never becomes a megabyte of error message
ECHO_LIMIT = 80
#: "allowed" and "why" texts are the project's own but may quote input: cut them here
TEXT_LIMIT = 600

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = 8
_REPR.maxdict = 6
_REPR.maxstring = _REPR.maxother = ECHO_LIMIT
_REPR.maxlong = 40


def _size(value):
    if isinstance(value, (str, bytes)):
        return f"{len(value):,} characters" if isinstance(value, str) else f"{len(value):,} bytes"
    try:
        return f"{len(value):,} items"
    except TypeError:
        return None


def short_repr(value, limit=ECHO_LIMIT) -> str:
    """``repr(value)`` of at most about ``limit`` characters, never built in full.

    Longer ones end in ``...`` and say how long the value is, e.g.
    ``'xxxx...' (5,000,000 characters)``.  Nested containers are cut by depth
    and by items (:mod:`reprlib`), so a deeply nested or huge value is never
    rendered whole.
    """
    if isinstance(value, (str, bytes)):
        if len(value) <= limit:
            r = repr(value)
            if len(r) <= 2 * limit:  # escapes may lengthen a short value
                return r
        return repr(value[:limit]) + f"... ({_size(value)})"
    try:
        r = _REPR.repr(value)
    except (ValueError, RecursionError):  # e.g. an int beyond str()'s digit limit
        r = f"<{type(value).__name__}>"
    if len(r) <= limit:
        return r
    size = _size(value)
    return r[:limit] + "..." + (f" ({size})" if size else "")


def short_text(text, limit=TEXT_LIMIT) -> str:
    """``str(text)`` cut to ``limit`` characters (with ``...`` and the length)."""
    s = text if isinstance(text, str) else str(text)
    if len(s) <= limit:
        return s
    return s[:limit] + f"... ({len(s):,} characters)"


class DebrisflowError(Exception):
    """Base class; ``exit_code`` is what ``debrisflow`` exits with."""

    exit_code = 1


class InputError(DebrisflowError):
    """Bad input: names the key, the value given and what is allowed (exit 2).

    The key and value are echoed shortened (:func:`short_repr`, :data:`ECHO_LIMIT`).
    """

    exit_code = 2

    def __init__(self, key, value, allowed, why=None):
        self.key, self.value, self.allowed, self.why = key, value, allowed, why
        msg = f"{short_text(key, 2 * ECHO_LIMIT)}: got {short_repr(value)}; " \
              f"allowed: {short_text(allowed)}"
        if why:
            msg += f" ({short_text(why)})"
        super().__init__(msg)


class SimulationError(DebrisflowError):
    """The simulation failed numerically; says when and where (exit 3)."""

    exit_code = 3


class RerunMismatch(DebrisflowError):
    """A rerun did not reproduce the stored values (exit 4)."""

    exit_code = 4
