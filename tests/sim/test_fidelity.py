"""Fidelity against trajectories recorded from EvoGym 2.0.0 itself (tests/fixtures/evogym).

The bar (issue 2): reset observation to 1e-9; robot and package centre of mass within 1e-3
for the first 100 steps; episode return within max(5 %, 0.05); final centre of mass within
0.05; same episode length (+-2 %). EvoGym is chaotic: with +-1e-9 action noise its own
trajectories part after 140-480 steps. A case counts as a *knife edge* when EvoGym's own
noisy replays (envelope.json, made by benchmarks/evogym_envelope.py) already break the
return or final-com bar; there our result must lie inside EvoGym's own envelope widened by
the same tolerance.
"""

import numpy as np
import pytest

from aiea_service.tasks.replay import make_case, replay
from tests.conftest import evogym_cases, load_case

pytestmark = pytest.mark.slow  # the fidelity suite against EvoGym's recorded episodes

CASES = evogym_cases()


@pytest.fixture(scope="module")
def results():
    cases = [load_case(n) for n in CASES]
    out = replay([make_case(str(c["task"]), c["body"], c["actions"]) for c in cases])
    return dict(zip(CASES, zip(cases, out)))


def tol(ref: float) -> float:
    return max(0.05, 0.05 * abs(ref))


@pytest.mark.parametrize("name", CASES)
def test_reset_observation(results, name):
    ref, got = results[name]
    np.testing.assert_allclose(got["obs0"], ref["obs0"], atol=1e-9, rtol=0)


@pytest.mark.parametrize("name", CASES)
def test_first_100_steps_track_evogym(results, name):
    ref, got = results[name]
    n = min(101, len(ref["com"]))
    err = np.abs(np.asarray(got["com"])[:n] - ref["com"][:n]).max()
    assert err < 1e-3, f"robot com off by {err:.2e} within the first {n - 1} steps"
    if "package_com" in ref:
        perr = np.abs(np.asarray(got["package_com"])[:n] - ref["package_com"][:n]).max()
        assert perr < 1e-3


@pytest.mark.parametrize("name", CASES)
def test_episode_length_and_ending(results, name):
    ref, got = results[name]
    steps = len(ref["reward"])
    assert abs(got["steps"] - steps) <= 0.02 * steps
    assert got["terminated"] == bool(ref["terminated"][-1])


@pytest.mark.parametrize("name", CASES)
def test_return_and_final_com(results, name, envelope):
    ref, got = results[name]
    ref_ret = float(ref["reward"].sum())
    final_err = float(np.linalg.norm(np.asarray(got["com"][-1]) - ref["com"][-1]))
    ok_ret = abs(got["return"] - ref_ret) <= tol(ref_ret)
    ok_com = final_err <= 0.05
    if ok_ret and ok_com:
        return
    env = envelope.get(name)
    assert env is not None, f"return {got['return']:.4f} vs {ref_ret:.4f}, final com off {final_err:.3f}, no envelope"
    noise = env["noise"]["1e-09"]
    rets = np.array(noise["returns"])
    spread_com = max(float(np.linalg.norm(np.asarray(c) - ref["com"][-1])) for c in noise["final_com"])
    knife_edge = (np.abs(rets - ref_ret) > tol(ref_ret)).any() or spread_com > 0.05
    assert knife_edge, (f"return {got['return']:.4f} vs EvoGym {ref_ret:.4f} / final com off {final_err:.3f}, "
                        "and EvoGym's own 1e-9 noise stays within the bar: a real mismatch")
    lo, hi = min(rets.min(), ref_ret), max(rets.max(), ref_ret)
    assert lo - tol(lo) <= got["return"] <= hi + tol(hi)
    assert final_err <= spread_com + 0.05
