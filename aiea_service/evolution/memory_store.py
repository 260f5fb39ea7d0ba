"""An in-memory Store (unit tests, notebooks); the Parquet archive is the production store."""

from __future__ import annotations

from .state import Candidate, RealDesign


class MemoryStore:
    def __init__(self):
        self.candidates: dict[int, list[Candidate]] = {}
        self.reals: dict[int, tuple[Candidate, object]] = {}
        self.costs: dict[int, dict] = {}
        self.audits: dict[int, tuple[Candidate, object]] = {}

    def write_audit(self, candidate: Candidate, result) -> None:
        self.audits[result.eval_id] = (candidate, result)

    def audited(self) -> set[int]:
        return set(self.audits)

    def candidates_written(self, generation: int) -> bool:
        return generation in self.candidates

    def write_candidates(self, generation: int, candidates: list[Candidate], costs: dict) -> None:
        self.candidates[generation] = list(candidates)
        self.costs[generation] = dict(costs)

    def write_real(self, candidate: Candidate, result, seconds: dict) -> None:
        if result.eval_id in self.reals:
            raise ValueError(f"evaluation {result.eval_id} written twice")
        self.reals[result.eval_id] = (candidate, result)

    def load(self) -> tuple[list[Candidate], list[RealDesign]]:
        cands = [c for g in sorted(self.candidates) for c in self.candidates[g]]
        reals = [RealDesign(r.eval_id, c.candidate_id, c.generation, c.body, c.origin, r.status, r.fitness, r.actions,
                             getattr(r, "reset_seed", None))
                 for c, r in (self.reals[k] for k in sorted(self.reals))]
        return cands, reals
