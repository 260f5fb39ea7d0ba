"""Real evaluation of a body: PPO training (stable-baselines3) -> fitness, a*, policy."""

from .ppo import PPOSettings, TrainingResult, train_body

__all__ = ["PPOSettings", "TrainingResult", "train_body"]
