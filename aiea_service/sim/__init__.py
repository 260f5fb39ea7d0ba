"""Batched Taichi re-implementation of EvoGym's soft-body physics."""
