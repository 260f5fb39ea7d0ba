"""Replays of a* reset with the seed its episode was recorded with (issue 11, item 3).

Catcher-v0 and BidirectionalWalker-v0 draw at reset; a candidate's inherited matrix must meet the
drop / goals its matched design's a* was recorded against, and so must every error replay.
"""

import numpy as np

from aiea_service.evolution.error_estimation import estimate_errors
from aiea_service.evolution.surrogate import score_generation

from .helpers import BODY_C, BODY_M, FakeRollout, design


def with_seed(d, seed):
    return type(d)(d.eval_id, d.body, d.actions, d.fitness, seed)


def test_candidate_and_error_replays_use_the_matched_designs_reset_seed():
    m = with_seed(design(0, BODY_M), 123456)
    other = with_seed(design(1, np.where(BODY_M == 1, 2, BODY_M)), 999)
    fake = FakeRollout(lambda b, a: float(a.sum()))
    score_generation("Catcher-v0", [BODY_C, BODY_M], [m, other], np.random.default_rng(0), rollout_fn=fake)
    errors, cands = fake.calls  # error replays first, then the candidates
    assert cands["seeds"] == [123456, 123456]  # both candidates match m (BODY_M itself at distance 0)
    assert set(errors["seeds"]) == {123456}  # only m is matched: its a* and perturbations, all with its seed


def test_designs_without_a_reset_seed_keep_the_old_seed_0():
    fake = FakeRollout(lambda b, a: 1.0)
    d = design(3, BODY_M)  # reset_seed None, as read from a version-1 archive
    estimate_errors("Catcher-v0", [d], np.random.default_rng(0), rollout_fn=fake)
    assert set(fake.calls[0]["seeds"]) == {0}
    score_generation("Catcher-v0", [BODY_C], [d], np.random.default_rng(0), rollout_fn=fake, with_error=False)
    assert fake.calls[-1]["seeds"] == [0]
