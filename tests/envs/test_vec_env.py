"""BatchedVecEnv against SB3's DummyVecEnv over the gymnasium env, SB3's checker, a PPO smoke run."""

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.wrappers import TimeLimit
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import aiea_service.envs  # noqa: F401  (registers aiea/*)
from aiea_service.envs import BatchedVecEnv
from aiea_service.tasks import TASKS
from tests.conftest import load_case
from tests.envs.conftest import bodies, strict_warnings


def dummy(task, body, n, max_episode_steps=None, monitor=True):
    def make():
        env = gymnasium.make(f"aiea/{task}", body=body, max_episode_steps=max_episode_steps)
        return Monitor(env) if monitor else env

    return DummyVecEnv([make for _ in range(n)])


def strip_time(infos):
    out = []
    for info in infos:
        info = dict(info)
        if "episode" in info:
            info["episode"] = {k: v for k, v in info["episode"].items() if k != "t"}
            out.append(info)
        else:
            out.append(info)
    return out


def assert_same_step(a, b, step):
    (oa, ra, da, ia), (ob, rb, db, ib) = a, b
    assert oa.dtype == ob.dtype == np.float64 and ra.dtype == rb.dtype == np.float32
    assert da.dtype == db.dtype == np.bool_
    np.testing.assert_array_equal(oa, ob, err_msg=f"obs at step {step}")
    np.testing.assert_array_equal(ra, rb, err_msg=f"reward at step {step}")
    np.testing.assert_array_equal(da, db, err_msg=f"done at step {step}")
    ia, ib = strip_time(ia), strip_time(ib)
    for i, (x, y) in enumerate(zip(ia, ib)):
        assert x.keys() == y.keys(), (step, i, x.keys(), y.keys())
        for k in x:
            if k == "terminal_observation":
                np.testing.assert_array_equal(x[k], y[k])
            else:
                assert x[k] == y[k], (step, i, k, x[k], y[k])


def run_both(task, body, actions, max_episode_steps=None, seed=None):
    n = actions.shape[1]
    ref = dummy(task, body, n, max_episode_steps)
    venv = BatchedVecEnv(task, body, n, max_episode_steps=max_episode_steps, monitor=True)
    if seed is not None:
        assert ref.seed(seed) == venv.seed(seed) == [seed + i for i in range(n)]
    np.testing.assert_array_equal(ref.reset(), venv.reset())
    counts = {"done": 0, "terminated": 0, "truncated": 0}
    ends = []  # (step, copy, info) of every episode end
    for t, acts in enumerate(actions):
        a, b = ref.step(acts), venv.step(acts)
        assert_same_step(a, b, t)
        for i, (info, done) in enumerate(zip(b[3], b[2])):
            if done:
                ends.append((t + 1, i, info))
            counts["done"] += int(done)
            counts["truncated"] += int(info["TimeLimit.truncated"])
            counts["terminated"] += int(done and not info["TimeLimit.truncated"])
    return ref, venv, counts, ends


def test_same_as_dummy_vec_env_across_truncations():
    body = bodies()["rand0"]
    n_act = int((body >= 3).sum())
    actions = np.random.default_rng(0).uniform(0.5, 1.7, size=(23, 3, n_act)).astype(np.float32)  # as PPO sends
    _, venv, counts, _ = run_both("Walker-v0", body, actions, max_episode_steps=7, seed=4)
    assert counts == {"done": 9, "terminated": 0, "truncated": 9}  # steps 7, 14, 21 for each copy
    assert venv.env_method("get_episode_lengths") == [[7, 7, 7]] * 3
    assert venv.env_method("get_total_steps", indices=[1]) == [23]


def test_same_as_dummy_vec_env_with_an_unstable_termination():
    """Copy 0 replays EvoGym's Carrier-v0 fixed/sine case (unstable at step 314, -3) and is
    reset alone; copies 1 and 2 reach the time limit at 320 and are reset later."""
    case = load_case("Carrier-v0__fixed__sine.npz")
    rec = case["actions"]
    steps = 326
    actions = np.ones((steps, 3, rec.shape[1]))
    actions[: len(rec), 0] = rec
    actions[:, 1] = 1.3
    actions[:, 2] = np.random.default_rng(1).uniform(0.6, 1.6, size=(steps, rec.shape[1]))
    ref, venv, counts, ends = run_both("Carrier-v0", case["body"], actions, max_episode_steps=320)
    assert counts == {"done": 3, "terminated": 1, "truncated": 2}
    assert [(t, i) for t, i, _ in ends] == [(314, 0), (320, 1), (320, 2)]
    unstable = ends[0][2]
    assert unstable["unstable"] and not unstable["TimeLimit.truncated"] and unstable["episode"]["l"] == 314
    assert venv.env_method("get_episode_lengths") == ref.env_method("get_episode_lengths") == [[314], [320], [320]]
    assert venv.env_method("get_episode_rewards") == ref.env_method("get_episode_rewards")


def test_obs_and_terminal_obs_are_fresh_arrays():
    venv = BatchedVecEnv("Walker-v0", bodies()["rand0"], 2, max_episode_steps=1)
    obs = venv.reset()
    obs2, _, dones, infos = venv.step(np.ones((2, venv.n_actuators)))
    assert dones.all() and not np.shares_memory(obs, obs2)
    assert not np.shares_memory(infos[0]["terminal_observation"], obs2)
    np.testing.assert_array_equal(obs2, obs)  # reset obs again (no reset-time randomness in Walker-v0)


def test_seed_reset_and_autoreset_seeding():
    venv = BatchedVecEnv("Walker-v0", bodies()["rand0"], 3, max_episode_steps=2)
    seen = []
    orig = venv.batch.reset

    def spy(mask=None, seeds=None):
        seen.append((None if mask is None else np.asarray(mask).tolist(), seeds))
        return orig(mask=mask, seeds=seeds)

    venv.batch.reset = spy
    venv.seed(10)
    venv.reset()
    venv.reset()  # seeds are used once, as in SB3
    a = np.ones((3, venv.n_actuators))
    venv.step(a)
    venv.step(a)  # time limit: autoreset without seeds
    assert seen == [(None, [10, 11, 12]), (None, None), ([True, True, True], None)]


def test_attrs_methods_wrappers_and_render():
    body = bodies()["speed_bot"]
    venv = BatchedVecEnv("Walker-v0", body, 3, render_mode="rgb_array")
    ref = dummy("Walker-v0", body, 3, monitor=False)
    assert venv.get_attr("render_mode") == ["rgb_array"] * 3 and venv.get_attr("render_mode", indices=1) == ["rgb_array"]
    assert venv.get_attr("observation_space") == ref.get_attr("observation_space")
    assert venv.get_attr("action_space") == ref.get_attr("action_space")
    assert venv.observation_space == ref.observation_space and venv.action_space == ref.action_space
    assert venv.metadata == ref.metadata
    venv.set_attr("tag", "x", indices=[1])
    assert venv.get_attr("tag", indices=[1]) == ["x"] and not venv.has_attr("tag") and venv.has_attr("body")
    with pytest.raises(AttributeError, match="fixed"):
        venv.set_attr("action_offset", 1.0)
    for w in (TimeLimit, gymnasium.Wrapper):
        assert venv.env_is_wrapped(w) == ref.env_is_wrapped(w) == [True] * 3
    assert venv.env_is_wrapped(Monitor) == ref.env_is_wrapped(Monitor) == [False] * 3
    assert BatchedVecEnv("Walker-v0", body, 2, monitor=True).env_is_wrapped(Monitor) == [True, True]
    with pytest.raises(AttributeError):
        venv.env_method("get_episode_rewards")
    venv.reset()
    frames = venv.env_method("render", indices=[0, 2])
    assert len(frames) == 2 and frames[0].shape == (240, 480, 3) and frames[0].dtype == np.uint8
    assert venv.render().shape == (480, 960, 3)  # 3 frames tiled 2 x 2
    with pytest.warns(UserWarning):
        assert BatchedVecEnv("Walker-v0", body, 1).render() is None


def test_bad_use_is_refused():
    venv = BatchedVecEnv("Walker-v0", bodies()["rand0"], 2)
    a = np.ones((2, venv.n_actuators))
    with pytest.raises(gymnasium.error.ResetNeeded):
        venv.step(a)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(a[:1])
    with pytest.raises(ValueError):
        BatchedVecEnv("Walker-v0", bodies()["rand0"], 0)


def test_sb3_check_env_on_the_gym_env():
    for body in bodies().values():
        with strict_warnings():
            sb3_check_env(gymnasium.make("aiea/Walker-v0", body=body), warn=True)
            sb3_check_env(gymnasium.make("aiea/Carrier-v0", body=body, action_offset=1.0), warn=True)


def test_ppo_smoke():
    torch.set_num_threads(1)
    venv = VecMonitor(BatchedVecEnv("Walker-v0", bodies()["speed_bot"], 2, max_episode_steps=50))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, device="cpu", seed=0, verbose=0)
    model.learn(128)
    assert model.num_timesteps == 128
    assert len(model.ep_info_buffer) == 2 * (64 // 50)  # VecMonitor reported each copy's episode end
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (2, venv.action_space.shape[0])
    # evaluate_policy reads Monitor's episode info when env_is_wrapped(Monitor) says so
    ev = BatchedVecEnv("Walker-v0", bodies()["speed_bot"], 2, max_episode_steps=20, monitor=True)
    rets, lens = evaluate_policy(model, ev, n_eval_episodes=2, return_episode_rewards=True)
    assert lens == [20, 20] and len(rets) == 2


def test_same_as_dummy_vec_env_with_reset_time_draws():
    """Catcher-v0 draws its drop at every reset: seeded copies and their autoresets agree."""
    if "Catcher-v0" not in TASKS:
        pytest.skip("Catcher-v0 not in the catalogue yet")
    body = bodies()["speed_bot"]
    n_act = int((body >= 3).sum())
    actions = np.random.default_rng(2).uniform(0.6, 1.6, size=(9, 3, n_act))
    _, venv, counts, _ = run_both("Catcher-v0", body, actions, max_episode_steps=4, seed=21)
    assert counts["truncated"] == 6
    venv.seed(21)
    obs = venv.reset()
    assert not np.array_equal(obs[0], obs[1])  # same body, different seeds: different drops
