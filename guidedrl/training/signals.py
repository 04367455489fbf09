"""Stopping a run cleanly: SIGINT/SIGTERM ask the loop to stop at the next episode end,
where it writes a checkpoint and raises :class:`RunInterrupted`; a second SIGINT (Ctrl-C
again) aborts. A second SIGTERM does not: a run's process can get one from whoever ends
the session and one from its study's driver, which stops its runs with SIGTERM (SIGKILL
is the way to abort without a checkpoint)."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from pathlib import Path

from guidedrl.errors import GuidedRLError


class RunInterrupted(GuidedRLError):
    """SIGINT/SIGTERM: the run stopped at a safe point after writing a checkpoint."""

    def __init__(self, signum: int, step: int, run_dir: Path):
        self.signum, self.step, self.run_dir = signum, step, run_dir
        name = signal.Signals(signum).name
        super().__init__(
            f"{name} at step {step}: checkpoint written; resume with "
            f"guidedrl train --resume {run_dir}"
        )

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


@contextlib.contextmanager
def stop_requests() -> Iterator[list[int]]:
    """A list that receives the number of the first SIGINT/SIGTERM while inside."""
    from guidedrl.training.wiring import warn

    stop: list[int] = []

    def handler(signum, frame):
        if stop:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # already stopping at the next episode end
        stop.append(signum)
        warn(f"{signal.Signals(signum).name} received: stopping at the next episode end")

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave signals to the caller
        pass
    try:
        yield stop
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
