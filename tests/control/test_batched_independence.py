"""A body's batched training is bit-identical alone, in a group of 12, in another slot and
with other companions (what keeps resume exact), and its zip opens in SB3."""

import numpy as np
import pytest
import torch

from aiea_service.body import random_body
from aiea_service.control.batched import train_bodies
from aiea_service.control.ppo import PPOSettings, evaluate, load_policy

pytestmark = pytest.mark.slow  # real PPO: groups of twelve trained against each body alone

SETTINGS = PPOSettings(updates=2, eval_every=1, n_steps=32, n_minibatches=2, rollout="numpy")


def _bodies(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_body(rng) for _ in range(n)]


TARGET = _bodies(21, 1)[0]


def _params(result) -> tuple[dict, dict]:
    model, stats = load_policy(result.policy)
    return {k: v.clone() for k, v in model.policy.state_dict().items()}, stats


def _same(a, b) -> None:
    assert a.fitness == b.fitness
    assert np.array_equal(a.actions, b.actions)
    assert a.evaluations == b.evaluations
    pa, sa = _params(a)
    pb, sb = _params(b)
    assert pa.keys() == pb.keys()
    for k in pa:
        assert torch.equal(pa[k], pb[k]), k
    assert np.array_equal(sa["mean"], sb["mean"]) and np.array_equal(sa["var"], sb["var"])


@pytest.fixture(scope="module")
def alone():
    return train_bodies("Walker-v0", [TARGET], [7], SETTINGS)[0]


OTHERS = _bodies(22, 14)


@pytest.fixture(scope="module")
def group():
    return train_bodies("Walker-v0", [TARGET] + OTHERS[:11], [7] + list(range(100, 111)), SETTINGS)


def test_group_of_twelve_slot_and_companions_do_not_change_a_body(alone, group):
    others = OTHERS
    _same(alone, group[0])
    moved = train_bodies("Walker-v0", others[11:14] + [TARGET], [200, 201, 202, 7], SETTINGS)
    _same(alone, moved[3])
    # the companions trained too, each as its own body (different results from the target)
    assert len({r.fitness for r in group}) > 1


def test_a_star_replays_to_the_fitness_in_a_batch(group):
    """What `aiea verify` checks: all a* replayed open loop in one batch give the fitnesses."""
    from aiea_service.tasks.rollout import rollout

    res = rollout("Walker-v0", [TARGET] + OTHERS[:11], [r.actions.astype(np.float64) for r in group])
    assert list(res.returns) == [r.fitness for r in group]


def test_policy_zip_opens_in_sb3_and_reproduces_the_fitness(alone):
    model, stats = load_policy(alone.policy)
    ret, acts, _ = evaluate(model, "Walker-v0", TARGET, stats, SETTINGS.clip_obs, seed=7)
    assert ret == alone.fitness and np.array_equal(acts, alone.actions)


def _learner_run(g: int, slot: int, flavor: str = "sb3") -> list:
    """Two batched updates of random data; body ``slot`` gets the target's data and weights."""
    from aiea_service.control.batched.learner import learning_rate, make_optimizer, ppo_update, set_learning_rate
    from aiea_service.control.batched.nets import GroupDims, StackedActorCritic

    s = PPOSettings(n_steps=40, n_minibatches=4, n_epochs=2, flavor=flavor, rollout="numpy")  # minibatches of 10: no vector-width multiple
    torch.set_num_threads(s.torch_threads)  # as GroupTrainer does: a multi-threaded reduction splits by group size
    n, d, a = s.n_steps, 34, 7
    dims = GroupDims((d,) * g, (a,) * g, 80, 32, s.hidden)
    net = StackedActorCritic(dims)
    gens = [np.random.default_rng(1000 + k) for k in range(g)]
    gens[slot] = np.random.default_rng(1)
    with torch.no_grad():
        for p in net.parameters():
            for k in range(g):
                p[k] = torch.as_tensor(gens[k].normal(0, 0.1, size=p.shape[1:]).astype(np.float32))
        for name in ("pi0", "vf0"):
            net.w[name][:, d:] = 0
        net.w["act"][:, :, a:] = 0
        net.b["act"][:, :, a:] = 0
        net.w["val"][:, :, 1:] = 0
        net.b["val"][:, :, 1:] = 0
    batch = {}
    for key, shape in (("obs", (n, 80)), ("actions", (n, 32)), ("values", (n,)), ("log_probs", (n,)),
                       ("advantages", (n,)), ("returns", (n,))):
        arr = np.stack([gens[k].normal(size=shape).astype(np.float32) for k in range(g)])
        if key in ("obs", "actions"):
            arr[:, :, (d if key == "obs" else a):] = 0
        batch[key] = torch.as_tensor(arr - (10 if key == "log_probs" else 0))
    orders = [np.stack([gens[k].permutation(n) for k in range(g)]) for _ in range(s.n_epochs)]
    opt = make_optimizer(net.parameters(), s)
    for u in range(2):
        if flavor == "evogym":
            set_learning_rate(opt, learning_rate(s, u))
        ppo_update(net, opt, torch.as_tensor(dims.action_mask()[:, None, :]), batch, orders, s)
    return [p[slot].detach().clone() for p in net.parameters()]


def test_learner_is_bit_identical_for_any_group_size_and_slot():
    """Past a SIMD width too (34 bodies: per-body scalars then take the vector loops)."""
    alone = _learner_run(1, 0)
    for g, slot in ((34, 33), (5, 2)):
        got = _learner_run(g, slot)
        assert all(torch.equal(x, y) for x, y in zip(alone, got)), (g, slot)


def test_evogym_learner_is_bit_identical_for_any_group_size_and_slot():
    """The evogym flavour's whole-batch advantage normalisation, max value loss and LR schedule
    are per body too."""
    alone = _learner_run(1, 0, "evogym")
    assert not all(torch.equal(x, y) for x, y in zip(alone, _learner_run(1, 0)))  # the flavours differ
    for g, slot in ((34, 33), (5, 2)):
        got = _learner_run(g, slot, "evogym")
        assert all(torch.equal(x, y) for x, y in zip(alone, got)), (g, slot)


def test_evogym_flavour_group_slot_and_companions_do_not_change_a_body():
    """A whole training (init gains, rollouts, updates, evaluations) under ``evogym``: alone and
    in a group of five in another slot, bit for bit; and not the sb3 flavour's result."""
    evo = PPOSettings(updates=2, eval_every=1, n_steps=32, n_minibatches=2, flavor="evogym", rollout="numpy")
    alone = train_bodies("Walker-v0", [TARGET], [7], evo)[0]
    moved = train_bodies("Walker-v0", OTHERS[:3] + [TARGET] + OTHERS[3:4], [200, 201, 202, 7, 203], evo)
    _same(alone, moved[3])
    sb3 = train_bodies("Walker-v0", [TARGET], [7], SETTINGS)[0]
    assert not np.array_equal(sb3.actions, alone.actions)


def test_sb3_predict_gives_the_learners_deterministic_actions():
    """PPO.load on the stored zip; predict(deterministic=True) == the stacked network's mean."""
    import io
    import zipfile

    from stable_baselines3 import PPO

    from aiea_service.control.batched import GroupTrainer
    from aiea_service.control.ppo import _policy_bytes

    tr = GroupTrainer("Walker-v0", [OTHERS[0], TARGET], [3, 7], SETTINGS)
    tr.update()
    g, d, a = 1, tr.dims.obs_dims[1], tr.dims.n_actions[1]
    tr.net.store_into(g, tr.models[g].policy)
    blob = _policy_bytes(tr.models[g], tr.obs_stats(g), SETTINGS)
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        model = PPO.load(io.BytesIO(z.read("model.zip")), device="cpu")
    obs = tr.buf.obs[:, g, 0, :d]  # normalised observations of the rollout
    predicted, _ = model.predict(obs, deterministic=True)
    with torch.no_grad():
        mean, _ = tr.net.forward(torch.as_tensor(tr.buf.obs[:, :, 0]).transpose(0, 1).contiguous())
    mine = np.clip(mean[g, :, :a].numpy(), -0.4, 0.6)
    assert predicted.shape == (SETTINGS.n_steps, a)
    assert np.allclose(predicted, mine, rtol=0, atol=1e-6)
