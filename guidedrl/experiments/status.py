"""A run's status: what the runner (:mod:`guidedrl.experiments.runner`) says of each run it
was given, and what a study keeps of it in ``OUT/status.json``.

A status is one of four kinds (:class:`Kind`) and, for two of them, a reason:

==============  ===========================================  ==============================
kind            what happened                                as text (``str``, status.json)
==============  ===========================================  ==============================
``DONE``        trained to its end by this call              ``done``
``FINISHED``    finished before: skipped                     ``skipped (finished)``
``IN_USE``      another process trains it, or another        ``skipped (in use by HOLDER)``
                study's driver claims it: skipped
``FAILED``      an exception, or a process that died         ``failed: REASON``
==============  ===========================================  ==============================

The text is what users see and what ``status.json`` holds (the format of every earlier
release): :meth:`RunStatus.to_json` writes it, :meth:`RunStatus.from_json` reads it back.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Kind(enum.Enum):
    """What became of a run."""

    DONE = "done"
    FINISHED = "finished"
    IN_USE = "in use"
    FAILED = "failed"


_IN_USE = "skipped (in use by "
_FAILED = "failed: "
_TEXT = {Kind.DONE: "done", Kind.FINISHED: "skipped (finished)"}


@dataclass(frozen=True)
class RunStatus:
    """A run's status: its :class:`Kind` and, for ``IN_USE`` and ``FAILED``, ``reason``:
    who holds the run (``pid N on HOST``, ``study pid N on HOST``) or why it failed (its
    first line names the error, a traceback may follow)."""

    kind: Kind
    reason: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.kind, Kind):
            raise TypeError(f"RunStatus.kind must be a Kind, got {self.kind!r}")
        if self.kind in _TEXT and self.reason:
            raise ValueError(f"a {self.kind.value} run status has no reason, got {self.reason!r}")

    @property
    def skipped(self) -> bool:
        """Not trained by this call: finished before, or trained by another process."""
        return self.kind in (Kind.FINISHED, Kind.IN_USE)

    @property
    def holder(self) -> str | None:
        """Who holds the run (``IN_USE`` only)."""
        return self.reason if self.kind is Kind.IN_USE else None

    @property
    def headline(self) -> str:
        """The first line of :meth:`__str__` (a failure's traceback left out)."""
        return str(self).splitlines()[0]

    def __str__(self) -> str:
        if self.kind is Kind.IN_USE:
            return f"{_IN_USE}{self.reason})"
        if self.kind is Kind.FAILED:
            return f"{_FAILED}{self.reason}"
        return _TEXT[self.kind]

    def to_json(self) -> str:
        """The status as ``status.json`` holds it: :meth:`__str__`."""
        return str(self)

    @classmethod
    def from_json(cls, text: str) -> RunStatus:
        """The status ``text`` (a value of ``status.json``, or :meth:`__str__`) stands for;
        ValueError for a text that is no status."""
        if not isinstance(text, str):
            raise ValueError(f"a run status is a string, got {text!r}")
        for kind, known in _TEXT.items():
            if text == known:
                return cls(kind)
        if text.startswith(_IN_USE) and text.endswith(")"):
            return cls(Kind.IN_USE, text[len(_IN_USE) : -1])
        if text.startswith(_FAILED):
            return cls(Kind.FAILED, text[len(_FAILED) :])
        raise ValueError(f"not a run status: {text[:80]!r}")


DONE = RunStatus(Kind.DONE)
FINISHED = RunStatus(Kind.FINISHED)


def in_use(holder: str) -> RunStatus:
    """The status of a run another process holds (:mod:`guidedrl.lock`) or another
    study's driver claims (:mod:`guidedrl.experiments.claims`)."""
    return RunStatus(Kind.IN_USE, holder)


def failed(reason: str) -> RunStatus:
    """The status of a run that failed for ``reason``."""
    return RunStatus(Kind.FAILED, reason)


__all__ = ["DONE", "FINISHED", "Kind", "RunStatus", "failed", "in_use"]
