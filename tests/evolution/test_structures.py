import hashlib
import subprocess
import sys

import numpy as np
import pytest

from aiea_service.body import VOXEL_PROBS, SearchExhaustedError, is_valid, random_body, sample_voxels
from aiea_service.evolution.structures import DesignIndex, body_hash, crossover, mutate, perturb_voxels

from .helpers import BODY_C, BODY_M


def within_sigmas(count: int, n: int, p: float, k: float = 5.0) -> bool:
    return abs(count / n - p) <= k * np.sqrt(p * (1 - p) / n)


# ------------------------------------------------------------------ sampling
def test_voxel_distribution_is_evogyms():
    assert np.allclose(VOXEL_PROBS, [3 / 7, 1 / 7, 1 / 7, 1 / 7, 1 / 7])
    rng = np.random.default_rng(1)
    cells = np.concatenate([sample_voxels(rng).ravel() for _ in range(8000)])  # 200k cells
    counts = np.bincount(cells, minlength=5)
    for code, p in enumerate([3 / 7] + [1 / 7] * 4):
        assert within_sigmas(counts[code], len(cells), p), (code, counts[code] / len(cells))


def test_cells_are_independent():
    rng = np.random.default_rng(2)
    grids = np.stack([sample_voxels(rng) for _ in range(8000)])
    a, b = grids[:, 0, 0] == 0, grids[:, 0, 1] == 0  # P(both empty) = (3/7)^2 if independent
    assert within_sigmas(int((a & b).sum()), len(grids), (3 / 7) ** 2)


def test_random_bodies_are_valid_and_keep_their_stream():
    rng = np.random.default_rng(3)
    bodies = [random_body(rng) for _ in range(200)]
    assert all(is_valid(b) and b.shape == (5, 5) and b.dtype == np.int8 for b in bodies)
    assert len({body_hash(b) for b in bodies}) > 190
    # the draws of EvoGym's sampler as the search made them before the body module existed: an
    # unbounded loop of rng.choice(5, p=weights / sum) until valid (runs reproduce bit for bit)
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    p = np.array([0.6, 0.2, 0.2, 0.2, 0.2])
    for _ in range(20):
        while True:
            ref = b.choice(5, size=(5, 5), p=p / p.sum()).astype(np.int8)
            if is_valid(ref):
                break
        assert np.array_equal(random_body(a), ref)


def test_random_body_is_bounded_and_checks_input():
    class NeverValid:  # a generator whose grids are all empty
        def choice(self, n, size, p):
            return np.zeros(size, dtype=np.int8)

    with pytest.raises(SearchExhaustedError, match="in 5 draws"):
        random_body(NeverValid(), max_draws=5)
    with pytest.raises(ValueError, match="max_draws"):
        random_body(np.random.default_rng(0), max_draws=0)
    with pytest.raises(ValueError, match="shape"):
        sample_voxels(np.random.default_rng(0), (0, 5))


def test_validity():
    assert is_valid(BODY_M) and is_valid(BODY_C)
    assert not is_valid(np.zeros((5, 5)))  # empty
    assert not is_valid(np.ones((5, 5)))  # no actuator
    split = np.zeros((5, 5), dtype=np.int8)
    split[0, 0], split[4, 4] = 3, 3
    assert not is_valid(split)  # two pieces
    diag = np.zeros((5, 5), dtype=np.int8)
    diag[0, 0], diag[1, 1] = 3, 4
    assert not is_valid(diag)  # diagonal is not 4-connected
    assert not is_valid(np.full((5, 5), 7))


# ------------------------------------------------------------------ mutation
def test_perturb_rate_and_redraw_distribution():
    rng = np.random.default_rng(4)
    parent = np.full((5, 5), 3, dtype=np.int8)
    kids = np.stack([perturb_voxels(parent, rng) for _ in range(4000)])  # 100k cells
    changed = kids != 3
    # redrawn with probability 0.1, and a redraw gives a different code with probability 6/7
    assert within_sigmas(int(changed.sum()), changed.size, 0.1 * 6 / 7)
    new = kids[changed]
    for code, p in [(0, 3 / 6), (1, 1 / 6), (2, 1 / 6), (4, 1 / 6)]:
        assert within_sigmas(int((new == code).sum()), new.size, p)
    assert np.array_equal(parent, np.full((5, 5), 3))  # parent untouched


def test_mutate_returns_first_valid_and_changes_accumulate():
    parent = BODY_M.copy()
    seen = []

    def reject_three(grid):
        seen.append(grid.copy())
        return len(seen) > 3

    child = mutate(parent, np.random.default_rng(5), validator=reject_three)
    assert len(seen) == 4 and np.array_equal(child, seen[-1])
    # attempt i+1 perturbs attempt i (not the parent again): replay the same stream by hand
    rng = np.random.default_rng(5)
    x = parent
    for got in seen:
        x = perturb_voxels(x, rng)
        assert np.array_equal(x, got)
    assert np.array_equal(parent, BODY_M)


def test_mutate_drift_grows_with_attempts():
    rng = np.random.default_rng(6)
    drift = np.zeros(10)
    for _ in range(300):
        seen = []
        mutate(BODY_M, rng, validator=lambda g, s=seen: s.append((g != BODY_M).sum()) or len(s) == 10)
        drift += seen
    drift /= 300  # expected Hamming distance after k passes: 25 * (1 - (1 - 0.1 * q)^k), grows with k
    assert drift[9] > 2.5 * drift[0] and np.all(np.diff(drift[[0, 3, 6, 9]]) > 0)


def test_mutate_gives_up_after_50_attempts():
    calls = []
    assert mutate(BODY_M, np.random.default_rng(0), validator=lambda g: calls.append(1) and False) is None
    assert len(calls) == 50
    calls.clear()
    assert mutate(BODY_M, np.random.default_rng(0), max_attempts=7, validator=lambda g: calls.append(1) and False) is None
    assert len(calls) == 7


def test_mutate_default_is_valid_and_reproducible():
    a = [mutate(BODY_M, np.random.default_rng(s)) for s in range(50)]
    b = [mutate(BODY_M, np.random.default_rng(s)) for s in range(50)]
    assert all(x is None or is_valid(x) for x in a)
    assert sum(x is not None for x in a) >= 40  # EvoGym's mutate can give up (about 4 % here)
    assert all((x is None and y is None) or np.array_equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("kwargs,msg", [({"rate": 1.5}, "rate"), ({"max_attempts": 0}, "max_attempts")])
def test_mutate_bad_input(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        mutate(BODY_M, np.random.default_rng(0), **kwargs)
    with pytest.raises(ValueError, match="invalid voxel code"):
        mutate(np.full((5, 5), 9), np.random.default_rng(0))


# ------------------------------------------------------------------ crossover
A3, B4 = np.full((5, 5), 3, dtype=np.int8), np.full((5, 5), 4, dtype=np.int8)  # every mix is valid


def test_crossover_probabilities_and_complementary_children():
    rng = np.random.default_rng(8)
    results = [crossover(A3, B4, rng) for _ in range(2000)]
    applied = [r for r in results if r.applied]
    assert within_sigmas(len(applied), len(results), 0.9)
    swapped = np.stack([r.children[0] == 4 for r in applied])
    assert within_sigmas(int(swapped.sum()), swapped.size, 0.3)
    for r in results:
        c0, c1 = r.children
        assert np.array_equal(c0 == 4, c1 == 3)  # one mask, two complementary children
        assert r.fell_back == (False, False)
        assert r.attempts == (1 if r.applied else 0)
    for r in results:
        if not r.applied:
            assert np.array_equal(r.children[0], A3) and np.array_equal(r.children[1], B4)


def test_crossover_probability_switches():
    rng = np.random.default_rng(9)
    assert not any(crossover(A3, B4, rng, p_crossover=0.0).applied for _ in range(50))
    assert all(crossover(A3, B4, rng, p_crossover=1.0).applied for _ in range(50))
    r = crossover(A3, B4, rng, p_crossover=1.0, p_swap=1.0)
    assert np.array_equal(r.children[0], B4) and np.array_equal(r.children[1], A3)


def test_crossover_retries_per_child_then_falls_back_to_parents():
    rng = np.random.default_rng(10)
    never = crossover(A3, B4, rng, p_crossover=1.0, max_attempts=6, validator=lambda g: False)
    assert never.fell_back == (True, True) and never.attempts == 6
    assert np.array_equal(never.children[0], A3) and np.array_equal(never.children[1], B4)
    # child 0 is valid only if cell (0,0) was not swapped, child 1 only if it was: they need different masks
    for _ in range(30):
        r = crossover(A3, B4, rng, p_crossover=1.0, validator=lambda g: g[0, 0] == 3)
        assert r.children[0][0, 0] == 3 and r.children[1][0, 0] == 3
        assert r.fell_back == (False, False) and r.attempts >= 2
    # real validity: children of two valid bodies are valid or copies of their parents
    for _ in range(100):
        r = crossover(BODY_M, BODY_C, rng)
        assert all(is_valid(c) for c in r.children)
        for c, p, fb in zip(r.children, (BODY_M, BODY_C), r.fell_back):
            assert not fb or np.array_equal(c, p)


def test_crossover_bad_input():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="same shape"):
        crossover(A3, np.full((4, 5), 3), rng)
    with pytest.raises(ValueError, match="p_swap"):
        crossover(A3, B4, rng, p_swap=-0.1)
    with pytest.raises(ValueError, match="p_crossover"):
        crossover(A3, B4, rng, p_crossover=2)


# ------------------------------------------------------------------ hash
def test_hash_is_canonical_and_stable():
    h = body_hash(BODY_M)
    assert h == hashlib.sha1(b"aiea-body-v1:5x5:" + BODY_M.astype(np.int8).tobytes()).hexdigest()
    assert h == "b7244e024474bc690925a07839a5933c75495d31"  # frozen: archives and resumed runs rely on it
    assert body_hash(BODY_M.astype(np.int64)) == h == body_hash(BODY_M.tolist()) == body_hash(np.asfortranarray(BODY_M))
    assert body_hash(BODY_C) != h
    flat = np.full((1, 6), 3)
    assert body_hash(flat) != body_hash(flat.reshape(6, 1)) != body_hash(flat.reshape(2, 3))
    code = "import numpy as np; from aiea_service.evolution.structures import body_hash; " \
           f"print(body_hash(np.array({BODY_M.tolist()})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONHASHSEED": "123", "PATH": ""})
    assert out.stdout.strip() == h
    with pytest.raises(ValueError, match="invalid voxel code"):
        body_hash(np.full((5, 5), 6))


# ------------------------------------------------------------------ dedupe
def test_design_index_rejects_evaluated_and_same_generation():
    def refusal(reg, body):  # (evaluated, generated) counts of a search that only proposes ``body``
        try:
            reg.search(lambda: body, max_draws=1)
        except SearchExhaustedError as exc:
            return exc.evaluated, exc.generated
        return None

    reg = DesignIndex(evaluated=[BODY_M])
    assert refusal(reg, BODY_M) == (1, 0)
    assert refusal(reg, BODY_C) is None and refusal(reg, BODY_C.copy()) == (0, 1)  # already generated
    reg.start_generation()
    assert refusal(reg, BODY_C) is None  # a surrogate-only body may come back in a later generation
    assert refusal(reg, BODY_M) == (1, 0)  # an evaluated one never does
    reg.add_evaluated(body_hash(BODY_C))
    reg.start_generation()
    assert refusal(reg, BODY_C) == (1, 0)
    with pytest.raises(ValueError, match="body_hash"):
        reg.add_evaluated("not-a-hash")


def test_design_index_search_is_bounded_and_says_why():
    reg = DesignIndex(evaluated=[BODY_M])
    proposals = iter([None, BODY_M, BODY_C])
    assert np.array_equal(reg.search(lambda: next(proposals), max_draws=3), BODY_C)
    with pytest.raises(SearchExhaustedError) as err:
        reg.search(lambda: BODY_C, what="a local-search mutant", max_draws=10)
    e = err.value
    assert (e.draws, e.invalid, e.evaluated, e.generated) == (10, 0, 0, 10)
    assert "a local-search mutant" in str(e) and "10 draws" in str(e) and "already generated" in str(e)
    calls = []
    with pytest.raises(SearchExhaustedError, match="4 proposals invalid"):
        reg.search(lambda: calls.append(1), max_draws=4)
    assert len(calls) == 4


def test_design_index_new_mutants_and_random_bodies_are_distinct():
    rng = np.random.default_rng(11)
    reg = DesignIndex(evaluated=[BODY_M])
    kids = [reg.new_mutant(BODY_M, rng) for _ in range(20)] + [reg.new_random(rng) for _ in range(20)]
    hashes = [body_hash(k) for k in kids]
    assert len(set(hashes)) == 40 and body_hash(BODY_M) not in hashes
    assert all(is_valid(k) for k in kids)
    # a neighbourhood that is exhausted: the only mutant this "operator" makes is already taken
    tiny = np.array([[3]], dtype=np.int8)
    reg.add_evaluated(tiny)
    with pytest.raises(SearchExhaustedError, match="mutant of body"):
        reg.new_mutant(tiny, rng, max_draws=30, rate=0.0)
