"""Training: the one loop (:mod:`.loop`) and the pieces it calls — wiring and resume
(:mod:`.setup`), loop state (:mod:`.state`), replay buffer, schedule, evaluation,
checkpoints, logging and signals."""

from guidedrl.training.loop import resume, train
from guidedrl.training.setup import episode_seed, make_env
from guidedrl.training.signals import RunInterrupted

__all__ = ["RunInterrupted", "episode_seed", "make_env", "resume", "train"]
