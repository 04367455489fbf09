"""guidedrl: guided soft actor-critic for partially observable continuous control.

Importing the package registers the environments; it does not import JAX, so the
CLI can set XLA's thread flags first.
"""

__version__ = "0.5.0"

from guidedrl import envs as envs  # noqa: E402  (registers the Gymnasium ids)
