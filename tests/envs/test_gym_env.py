"""EvoGymEnv and the gymnasium registration: API conformance, time limit, seeding, rendering."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import TimeLimit

import aiea_service.envs as envs
from aiea_service.envs import EvoGymEnv
from aiea_service.tasks import TASKS, get_task
from tests.conftest import load_case
from tests.envs.conftest import bodies, strict_warnings

ROOT = Path(__file__).parents[2]
TASK_IDS = sorted(TASKS)


def rollout(env, actions, seed=None):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


def assert_same_rollout(a, b):
    assert len(a) == len(b)
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]


def test_every_task_is_registered():
    ids = {envs.env_id(t) for t in TASKS}
    assert ids <= set(gymnasium.registry)
    assert set(envs.register_envs()) == ids  # idempotent
    for t in TASKS:
        spec = gymnasium.spec(envs.env_id(t))
        assert spec.max_episode_steps == TASKS[t].max_steps
        assert spec.namespace == "aiea" and spec.kwargs == {"task": t}


# Walker-v0 in the fast tier, every other task in the slow one (the checkers step each task's world)
@pytest.mark.parametrize("task", [t if t == "Walker-v0" else pytest.param(t, marks=pytest.mark.slow) for t in TASK_IDS])
def test_check_env_and_make_every_task(task):
    spec = get_task(task)
    for name, body in bodies().items():
        env = gymnasium.make(f"aiea/{task}", body=body, render_mode="rgb_array")
        assert isinstance(env, TimeLimit) and env.spec.max_episode_steps == spec.max_steps, name
        with strict_warnings():
            check_env(env.unwrapped)  # includes the render and close checks (the env has a spec)
        u = env.unwrapped
        assert u.observation_space.shape == (spec.obs_dim(int(u.batch.sim.n_robot_points[0])),)
        assert u.observation_space.dtype == np.float64 and u.action_space.dtype == np.float64
        np.testing.assert_array_equal(u.action_space.low, 0.6)
        np.testing.assert_array_equal(u.action_space.high, 1.6)
        assert u.action_space.shape == (int((body >= 3).sum()),)
        obs, info = env.reset(seed=0)
        assert obs.dtype == np.float64 and obs.shape == u.observation_space.shape and info == {}
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert isinstance(r, float) and term is False and trunc is False
        assert info == {"unstable": False, "failed": False}
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.shape == (240, 480, 3) and frame.std() > 0
        env.close()


@pytest.mark.slow  # a Python subprocess
def test_make_without_import_via_module_prefix():
    """Gymnasium 1.x has no entry-point plugins: 'aiea_service.envs:aiea/<id>' imports for you."""
    code = ("import gymnasium, numpy as np\n"
            "assert 'aiea/Walker-v0' not in gymnasium.registry\n"
            "env = gymnasium.make('aiea_service.envs:aiea/Walker-v0', body=np.full((2, 3), 3))\n"
            "print(env.spec.id, env.spec.max_episode_steps, env.reset(seed=1)[0].shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-3:] == ["aiea/Walker-v0", "500", "(26,)"]  # 12 points: 24 + 2


def test_time_limit_comes_only_from_the_wrapper():
    body = bodies()["rand0"]
    short = replace(get_task("Walker-v0"), max_steps=3)
    raw = EvoGymEnv(short, body)
    raw.reset(seed=0)
    a = np.ones(raw.action_space.shape)
    for _ in range(6):  # past the spec's horizon: the raw env never truncates
        _, _, term, trunc, _ = raw.step(a)
        assert not term and not trunc
    env = TimeLimit(EvoGymEnv(short, body), max_episode_steps=6)  # longer than the spec's 3
    env.reset(seed=0)
    truncs = [env.step(a)[3] for _ in range(6)]
    assert truncs == [False] * 5 + [True]
    env = gymnasium.make("aiea/Walker-v0", body=body, max_episode_steps=4)
    env.reset(seed=0)
    assert [env.step(a)[3] for _ in range(4)] == [False, False, False, True]


def test_seed_gives_same_reset_and_trajectory():
    body = bodies()["speed_bot"]
    rng = np.random.default_rng(3)
    acts = rng.uniform(0.6, 1.6, size=(40, int((body >= 3).sum())))
    e1 = gymnasium.make("aiea/Walker-v0", body=body)
    e2 = gymnasium.make("aiea/Walker-v0", body=body)
    r1 = rollout(e1, acts, seed=11)
    assert_same_rollout(r1, rollout(e2, acts, seed=11))
    assert_same_rollout(r1, rollout(e1, acts, seed=11))  # same env, re-seeded after an episode
    assert e1.unwrapped.np_random.bit_generator.state == e2.unwrapped.np_random.bit_generator.state
    e1.reset(seed=12)
    assert e1.unwrapped.np_random.bit_generator.state != e2.unwrapped.np_random.bit_generator.state


def test_seed_is_passed_to_task_batch():
    env = EvoGymEnv("Walker-v0", bodies()["rand0"])
    seen = []
    orig = env.batch.reset

    def spy(mask=None, seeds=None):
        seen.append(seeds)
        return orig(mask=mask, seeds=seeds)

    env.batch.reset = spy
    env.reset(seed=5)
    env.reset()
    env.reset(seed=7)
    assert seen == [[5], None, [7]]


def test_action_offset_reproduces_evogym_1_convention():
    body = bodies()["rand0"]
    n = int((body >= 3).sum())
    base = EvoGymEnv("Walker-v0", body)
    off = EvoGymEnv("Walker-v0", body, action_offset=1.0)
    np.testing.assert_allclose(off.action_space.low, -0.4, atol=1e-15)
    np.testing.assert_allclose(off.action_space.high, 0.6, atol=1e-15)
    acts = np.random.default_rng(0).uniform(-0.6, 0.8, size=(20, n))  # some outside the box: clipped
    assert_same_rollout(rollout(base, acts + 1.0, seed=0), rollout(off, acts, seed=0))


def test_bad_use_is_refused():
    body = bodies()["rand0"]
    env = EvoGymEnv("Walker-v0", body)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(env.action_space.sample())
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.ones(env.n_actuators + 1))
    with pytest.raises(ValueError, match="render_mode"):
        EvoGymEnv("Walker-v0", body, render_mode="human")
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None  # no render_mode: gymnasium's convention


@pytest.mark.parametrize("task", ["Catcher-v0", "BidirectionalWalker-v0"])
def test_reset_time_draws_follow_the_seed(task):
    """Tasks that draw at reset (Catcher-v0's drop, BidirectionalWalker-v0's goals)."""
    if task not in TASKS:
        pytest.skip(f"{task} not in the catalogue yet")
    body = bodies()["speed_bot"]
    e1 = gymnasium.make(f"aiea/{task}", body=body)
    e2 = gymnasium.make(f"aiea/{task}", body=body)
    a = np.ones(e1.action_space.shape)
    firsts = []
    for seed in (1, 2):
        o1, o2 = e1.reset(seed=seed)[0], e2.reset(seed=seed)[0]
        np.testing.assert_array_equal(o1, o2)
        firsts.append(o1)
        np.testing.assert_array_equal(e1.step(a)[0], e2.step(a)[0])
        np.testing.assert_array_equal(e1.reset()[0], e2.reset()[0])  # the stream goes on alike
    assert not np.array_equal(firsts[0], firsts[1])  # the seed matters


def test_unstable_termination_and_stepping_past_it():
    """EvoGym's Carrier-v0 fixed/sine case: self-intersection abort at step 314 (-3, terminated)."""
    case = load_case("Carrier-v0__fixed__sine.npz")
    env = gymnasium.make("aiea/Carrier-v0", body=case["body"])
    out = rollout(env, case["actions"])
    assert len(out) - 1 == 314
    obs, r, term, trunc, info = out[-1]
    assert term and not trunc and info == {"unstable": True, "failed": False}
    assert abs(r - case["reward"][-1]) < 1e-9
    np.testing.assert_allclose(out[0], case["obs0"], atol=1e-12)
    raw = env.unwrapped  # past the end (undefined in gymnasium): nothing moves, no reward
    obs2, r2, term2, trunc2, _ = raw.step(case["actions"][-1])
    assert (r2, term2, trunc2) == (0.0, True, False)
    np.testing.assert_array_equal(obs2, obs)
