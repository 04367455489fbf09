"""Training: the one loop (:mod:`.loop`) and the pieces it calls — wiring and resume
(:mod:`.wiring`), loop state (:mod:`.state`), replay buffer, schedule, evaluation,
checkpoints, logging and signals."""

from guidedrl.training.loop import resume, train
from guidedrl.training.signals import RunInterrupted
from guidedrl.training.wiring import episode_seed, make_env

__all__ = ["RunInterrupted", "episode_seed", "make_env", "resume", "train"]
