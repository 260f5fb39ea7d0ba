"""Population-batched PPO (the learner lives in ``aiea_service.control.batched``)."""

from .batched import GroupTrainer, train_bodies

__all__ = ["GroupTrainer", "train_bodies"]
