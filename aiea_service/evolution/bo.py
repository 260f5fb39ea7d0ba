"""BO baseline: a Gaussian process over one-hot bodies with a Hamming-type kernel, batch
Thompson sampling over a pool of valid candidates (issue 4; the paper's BO is EvoGym's, GPyOpt
over a categorical genome of 25 cells with batch Thompson sampling).

Each round: fit the GP to every real evaluation (hyperparameters by marginal likelihood on a
small grid), build a pool of 1,000 new valid bodies, draw one joint posterior sample over the
pool per batch slot and take its argmax (distinct bodies), batch size = population size (capped
by the budget).

The pool (``variant``): ``paper`` (default) draws every candidate uniformly over valid bodies
from EvoGym's distribution (``sample_robot``: i.i.d. voxels, redrawn until connected with an
actuator), the search space GPyOpt's constrained categorical domain samples; ``mutants`` is
half random bodies, half mutants of the current top designs, an evolutionary proposal the
paper's BO does not have (it makes the baseline stronger).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .encoding import hamming_matrix, one_hot
from .state import Generation, GenerationPlan, History, Proposal, Proposer

POOL = 1000
POOLS = ("paper", "mutants")  # BO's values of RunConfig.variant
LENGTHS = (2.0, 4.0, 8.0, 16.0)
NOISE = (1e-3, 1e-2, 1e-1)


@dataclass(frozen=True)
class Params:
    pop_size: int  # the batch size (capped by the budget)
    max_evals: int
    variant: str = "paper"  # the pool: paper | mutants
    pool_size: int = POOL

    def __post_init__(self) -> None:
        if self.variant not in POOLS:
            raise ValueError(f"BO's variant must be one of {POOLS}, got {self.variant!r}")


State = History  # BO keeps nothing but the real evaluations (the GP is refitted every round)


def kernel(d: np.ndarray, length: float) -> np.ndarray:
    return np.exp(-d / length)


class HammingGP:
    """Exact GP regression on standardised targets; k(x, y) = s^2 exp(-d_H(x, y) / l)."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> HammingGP:
        self.X = X
        self.mu, self.sd = float(y.mean()), float(y.std() or 1.0)
        z = (y - self.mu) / self.sd
        d = hamming_matrix(X, X)
        best = None
        for length in LENGTHS:
            for noise in NOISE:
                K = kernel(d, length) + noise * np.eye(len(X))
                try:
                    L = np.linalg.cholesky(K)
                except np.linalg.LinAlgError:
                    continue
                alpha = np.linalg.solve(L.T, np.linalg.solve(L, z))
                nll = 0.5 * z @ alpha + np.log(np.diag(L)).sum()
                if best is None or nll < best[0]:
                    best = (nll, length, noise, L, alpha)
        _, self.length, self.noise, self.L, self.alpha = best
        return self

    def posterior(self, Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean (n,) and covariance (n, n) of the latent function at Xs, in target units."""
        Ks = kernel(hamming_matrix(Xs, self.X), self.length)
        mean = Ks @ self.alpha
        v = np.linalg.solve(self.L, Ks.T)
        cov = kernel(hamming_matrix(Xs, Xs), self.length) - v.T @ v
        return self.mu + self.sd * mean, self.sd ** 2 * cov


def plan(pop_size: int, n_evals: int, max_evals: int, variant: str = "paper") -> GenerationPlan:
    """A batch of N (capped by the evaluations left), every pick trained."""
    batch = min(pop_size, max_evals - n_evals)
    return GenerationPlan(batch, batch)


def ask(state: State, params: Params, rng: np.random.Generator) -> tuple[Proposal, State]:
    """Fit the GP, draw a pool, pick a batch by Thompson sampling; every pick is selected."""
    new = Proposer(state)
    ok = state.ok()
    gp = HammingGP().fit(one_hot([d.body for d in ok]), np.array([d.fitness for d in ok]))
    top = state.ranked()[:params.pop_size]
    pool, origin, parent = [], [], []
    while len(pool) < params.pool_size:  # ALGO LOGIC: uniform valid bodies; --variant mutants: every other one a mutant
        if params.variant == "paper" or len(pool) % 2 == 0:
            pool.append(new.index.new_random(rng))
            origin.append("init")  # drawn like the initial population
            parent.append(None)
        else:
            p = top[int(rng.integers(len(top)))]
            pool.append(new.index.new_mutant(p.body, rng))
            origin.append("mutation")
            parent.append(p.eval_id)
    mean, cov = gp.posterior(one_hot(pool))
    jitter = 1e-9 * max(float(np.abs(np.diag(cov)).max()), 1e-12)
    L = np.linalg.cholesky(cov + jitter * np.eye(len(pool)))
    batch = plan(params.pop_size, state.n_evals, params.max_evals).trainings
    chosen: list[int] = []
    while len(chosen) < batch:
        draw = mean + L @ rng.standard_normal(len(pool))  # ALGO LOGIC: one joint posterior sample per slot
        draw[chosen] = -np.inf
        chosen.append(int(np.argmax(draw)))
    out = tuple(new.candidate(pool[i], origin[i], parent[i], selected=True, predicted=float(mean[i])) for i in chosen)
    return Proposal(out, {"pool": float(len(pool)), "gp_length": gp.length, "gp_noise": gp.noise}), new.state(state)


def tell(state: State, params: Params, generation: Generation) -> State:
    """The batch's trainings join the real evaluations the next GP is fitted on."""
    return state.advanced(generation)
