"""The plain SB3 zip of ``aiea export`` (aiea_service/sb3_zip.py), on an untrained model: fast."""

from __future__ import annotations

import base64
import io
import json
import zipfile

import numpy as np

from aiea_service.control.ppo import PPOSettings, build_model
from aiea_service.sb3_zip import portable_pickle, write_plain_ppo_zip


def test_plain_zip_loads_with_plain_ppo_and_acts_as_the_model(tmp_path):
    from dataclasses import asdict

    from stable_baselines3 import PPO

    body = np.array([[3, 3, 3], [3, 0, 3]])
    settings = PPOSettings(n_steps=16, updates=1)
    model, _ = build_model("Walker-v0", body, settings, seed=3)
    buf = io.BytesIO()
    model.save(buf)  # what training stores: FastPPO's own save
    stored = PPO.load(io.BytesIO(buf.getvalue()), device="cpu")
    path = write_plain_ppo_zip(stored, tmp_path / "policy.zip", asdict(settings))
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            raw = base64.b64decode(value[":serialized:"])
            for bad in (b"numpy._core", b"numpy.core", b"aiea_service"):
                assert bad not in raw, (key, bad)
    assert "_last_obs" not in data and "lr_schedule" not in data  # training state, rebuilt by SB3
    assert data["clip_range"] == 0.1 and data["learning_rate"] == 2.5e-4 and data["n_steps"] == 16
    plain = PPO.load(path, device="cpu")
    assert plain.policy_kwargs["optimizer_kwargs"] == {"eps": 1e-5}  # no fused flag (older torch on CPU)
    obs = np.random.default_rng(0).normal(size=(5, model.observation_space.shape[0])).astype(np.float32)
    a, _ = plain.predict(obs, deterministic=True)
    b, _ = model.predict(obs, deterministic=True)
    assert np.array_equal(a, b)


def test_portable_pickle_refuses_what_numpy_1_cannot_read():
    import pickle

    arr = np.arange(6, dtype=np.float32).reshape(2, 3)
    back = pickle.loads(portable_pickle({"a": arr, "d": np.dtype("int8"), "s": np.float64(2.5)}))
    assert back["a"].dtype == np.float32 and np.array_equal(back["a"], arr) and back["d"] == np.dtype("int8")
    assert b"numpy._core" in pickle.dumps(arr)  # why the portable pickler exists (numpy 2)

    import pytest

    with pytest.raises(ValueError, match="aiea_service"):  # a class of this package: not there elsewhere
        portable_pickle(PPOSettings())
