"""The progress display of ``aiea run`` and ``aiea resume``: one status line on stderr."""

from __future__ import annotations

import sys


class Progress:
    """One status line on stderr: generation, real evaluations used / budget, best so far."""

    def __init__(self, budget: int, enabled: bool = True):
        self.budget, self.enabled = budget, enabled
        self.tty = sys.stderr.isatty()
        self.used, self.best, self.generation = 0, None, 0

    def __call__(self, event: dict) -> None:
        if event.get("event") == "evaluation":
            self.used += 1
            if event.get("fitness") is not None and (self.best is None or event["fitness"] > self.best):
                self.best = event["fitness"]
        elif event.get("event") == "generation":
            self.used, self.generation = event["evals_used"], event["generation"]
            # the run's own figures: a resumed run starts this display knowing neither its budget nor
            # the best of the generations stored before it
            self.budget = event.get("budget") or self.budget
            if event.get("best_reward") is not None:
                self.best = event["best_reward"]
        if not self.enabled:
            return
        width = 24
        done = int(width * min(self.used, self.budget) / max(self.budget, 1))
        best = "-" if self.best is None else f"{self.best:.4f}"
        line = (f"gen {self.generation:3d} [{'#' * done}{'.' * (width - done)}] {self.used}/{self.budget} real "
                f"evals, best {best}")
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif event.get("event") == "generation":
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty and not getattr(self, "closed", False):
            print(file=sys.stderr)
        self.closed = True
