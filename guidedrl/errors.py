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
