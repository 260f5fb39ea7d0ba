"""BO's candidate pool (issue 11, item 4): by default uniform over valid bodies from EvoGym's
distribution, as the paper's (EvoGym's) BO searches; ``--variant mutants`` keeps the old pool of
half mutants of the top designs."""

import numpy as np
import pytest

from aiea_service.body import is_valid, random_body
from aiea_service.evolution.bo import Params, State, ask
from aiea_service.evolution.state import RealDesign


def state_of_random_designs(n=6, seed=1) -> State:
    rng, designs = np.random.default_rng(seed), []
    for i in range(n):
        b = random_body(rng)
        designs.append(RealDesign(i, i, 0, b, "init", "ok", float(i), np.ones((3, int((b >= 3).sum())))))
    return State(designs=tuple(designs), next_candidate_id=n, generation=1)


def whole_pool(variant):
    # batch = pool size, so every pool member comes back as a candidate
    plan, _ = ask(state_of_random_designs(), Params(pop_size=300, max_evals=10_000, variant=variant, pool_size=300),
                  np.random.default_rng(0))
    return plan.candidates


def test_default_pool_is_uniform_over_valid_bodies():
    cands = whole_pool("paper")
    assert len(cands) == 300 and all(c.origin == "init" and c.parent_eval_id is None for c in cands)
    assert all(is_valid(c.body) for c in cands) and len({c.body.tobytes() for c in cands}) == 300
    ref = np.stack([random_body(np.random.default_rng(100 + i)) for i in range(600)])
    got = np.stack([c.body for c in cands])
    for code in range(5):  # voxel frequencies of EvoGym's valid-body distribution
        assert abs(np.mean(got == code) - np.mean(ref == code)) < 0.025, code


def test_mutants_variant_keeps_the_half_mutant_pool():
    cands = whole_pool("mutants")
    origins = [c.origin for c in cands]
    assert origins.count("mutation") == 150 and origins.count("init") == 150
    top = {5, 4, 3, 2, 1, 0}
    assert all(c.parent_eval_id in top for c in cands if c.origin == "mutation")


def test_bo_refuses_other_variants():
    with pytest.raises(ValueError, match="variant"):
        Params(pop_size=2, max_evals=10, variant="code")


def test_a_variant_the_algorithm_lacks_is_a_config_error(capsys):
    from pydantic import ValidationError

    from aiea_service.cli import main
    from aiea_service.config import RunConfig

    assert RunConfig(task="Walker-v0", algorithm="bo", variant="mutants").variant == "mutants"
    for algorithm, variant in (("aiea", "mutants"), ("bo", "code")):
        with pytest.raises(ValidationError, match="has no variant"):
            RunConfig(task="Walker-v0", algorithm=algorithm, variant=variant)
    assert main(["run", "--task", "Walker-v0", "--variant", "mutants", "--max-evals", "30", "--local"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "has no variant 'mutants'" in err
