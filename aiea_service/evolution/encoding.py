"""One-hot encoding of bodies for the model-based baselines (BO, RFEA)."""

from __future__ import annotations

import numpy as np

N_CODES = 5  # empty, rigid, soft, horizontal actuator, vertical actuator


def one_hot(bodies) -> np.ndarray:
    """(n, h*w*5) float one-hot rows, cell-major."""
    arr = np.asarray([np.asarray(b, dtype=np.int64).ravel() for b in bodies])
    out = np.zeros((len(arr), arr.shape[1] * N_CODES))
    rows = np.repeat(np.arange(len(arr)), arr.shape[1])
    cols = (np.arange(arr.shape[1]) * N_CODES)[None, :] + arr
    out[rows, cols.ravel()] = 1.0
    return out


def hamming_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamming distance (number of differing cells) between one-hot rows."""
    return (a.shape[1] // N_CODES) - a @ b.T
