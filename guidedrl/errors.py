"""User-facing errors.

Anything a user can get wrong (a flag, an environment id, a file) raises a
:class:`GuidedRLError`. The CLI prints its message on one line and exits
non-zero; the Python API lets it propagate. Programming errors stay ordinary
exceptions with tracebacks.
"""


class GuidedRLError(Exception):
    """An error caused by user input, reported as one line without a traceback."""


class ConfigError(GuidedRLError, ValueError):
    """A configuration value is invalid; the message names the field and the value."""


class PolicyFileError(GuidedRLError):
    """A policy or checkpoint file is missing, foreign, truncated or inconsistent."""


def check_count(flag: str, value: object, *, minimum: int = 1) -> None:
    """ConfigError unless ``value`` is an integer (not a bool) >= ``minimum`` (1 or 0).

    The one wording of every count a user passes (``--seeds``, ``--workers``,
    ``--episodes``, ``--start-steps``, ...): ``"--seeds must be a positive integer,
    got 0"``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        kind = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ConfigError(f"{flag} must be {kind}, got {value!r}")
