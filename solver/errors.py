"""Errors a user can act on, each with the exit code the CLI returns."""


class DebrisflowError(Exception):
    """Base class; ``exit_code`` is what ``debrisflow`` exits with."""

    exit_code = 1


class InputError(DebrisflowError):
    """Bad input: names the key, the value given and what is allowed (exit 2)."""

    exit_code = 2

    def __init__(self, key, value, allowed, why=None):
        self.key, self.value, self.allowed, self.why = key, value, allowed, why
        msg = f"{key}: got {value!r}; allowed: {allowed}"
        if why:
            msg += f" ({why})"
        super().__init__(msg)


class SimulationError(DebrisflowError):
    """The simulation failed numerically; says when and where (exit 3)."""

    exit_code = 3


class RerunMismatch(DebrisflowError):
    """A rerun did not reproduce the stored values (exit 4)."""

    exit_code = 4
