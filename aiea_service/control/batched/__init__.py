"""Population-batched PPO: G bodies of one task trained together (see ``trainer``)."""

from .trainer import GroupTrainer, train_bodies

__all__ = ["GroupTrainer", "train_bodies"]
