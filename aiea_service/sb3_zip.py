"""A plain stable-baselines3 PPO zip that ``stable_baselines3.PPO.load`` reads under numpy 1 and 2.

``PPO.save`` cloudpickles what it cannot write as JSON (the spaces, the policy class and kwargs,
the schedules, the last observation). Under numpy 2 an array pickles as
``numpy._core.multiarray._reconstruct``, a module numpy before 1.26 does not have, and the
schedules and the training's FastPPO state name classes of this package. This writer keeps only
the attributes a plain ``PPO`` has, writes numbers as JSON (``learning_rate``, ``clip_range``:
``PPO._setup_model`` turns them back into schedules), drops the rollout state (``_last_obs``:
``learn`` resets the env anyway), and pickles the rest with arrays as ``numpy.array(list, dtype)``
and dtypes as ``numpy.dtype(str)``: names every numpy since 1.0 has. The weights and Adam's state
go through ``torch.save`` as SB3 writes them (no numpy inside).
"""

from __future__ import annotations

import base64
import io
import pickle
from collections import deque
from pathlib import Path

import numpy as np

# attributes of a stored training that are training-loop state, not the model (SB3 rebuilds or resets them)
ROLLOUT_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer",
                 "lr_schedule")
FORBIDDEN_IN_PICKLES = (b"numpy._core", b"numpy.core", b"aiea_service")


class _PortablePickler(pickle.Pickler):
    """Arrays, dtypes and numpy scalars by the public constructors both numpy 1 and 2 have."""

    def reducer_override(self, obj):
        if isinstance(obj, np.ndarray):
            return np.array, (obj.tolist(), obj.dtype.str)
        if isinstance(obj, np.dtype):
            return np.dtype, (obj.str,)
        if isinstance(obj, np.generic):
            return np.array(obj).dtype.type, (obj.item(),)
        if isinstance(obj, deque):
            return deque, (list(obj), obj.maxlen)
        return NotImplemented


def portable_pickle(obj) -> bytes:
    """``obj`` pickled (protocol 4: Python 3.8+) without numpy's private module paths."""
    buf = io.BytesIO()
    _PortablePickler(buf, protocol=4).dump(obj)
    out = buf.getvalue()
    bad = [b.decode() for b in FORBIDDEN_IN_PICKLES if b in out]
    if bad:
        raise ValueError(f"cannot pickle {type(obj).__name__} portably: it refers to {', '.join(bad)}")
    return out


def _serialised(value) -> dict:
    """SB3's own JSON form of a pickled attribute (``json_to_data`` unpickles ``:serialized:``)."""
    return {":type:": str(type(value)), ":serialized:": base64.b64encode(portable_pickle(value)).decode()}


def write_plain_ppo_zip(model, path: str | Path, settings: dict | None = None) -> Path:
    """Write ``model`` (a loaded SB3 PPO of this package) as a plain SB3 PPO zip at ``path``.

    ``settings``: the training's PPOSettings as a dict (for the schedules' constant values).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.save_util import is_json_serializable, save_to_zip_file

    from .control.ppo import ACTION_OFFSET
    from .envs.gym_env import make_spaces

    settings = settings or {}
    plain_keys = set(PPO(ActorCriticPolicy, env=None, _init_setup_model=False).__dict__)
    plain_keys -= set(model._excluded_save_params()) | set(ROLLOUT_STATE)
    plain_keys |= {"observation_space", "action_space", "n_envs"}
    # fresh spaces as training made them: no random generator attached, nothing else to pickle
    obs, act = make_spaces(model.observation_space.shape[0], model.action_space.shape[0], ACTION_OFFSET)
    data: dict = {}
    for key in sorted(plain_keys):
        if key in ("observation_space", "action_space"):
            value = obs if key == "observation_space" else act
        elif key in ("learning_rate", "clip_range", "clip_range_vf"):
            value = settings.get(key, getattr(model, key, None))
            if callable(value):  # a schedule object: SB3 rebuilds it from the number
                value = value(1.0)
        elif key == "policy_class":
            value = ActorCriticPolicy
        elif key == "policy_kwargs":
            value = dict(model.policy_kwargs)
            # torch's fused Adam needs a recent torch on CPU; the rule is the same without it
            value["optimizer_kwargs"] = {k: v for k, v in (value.get("optimizer_kwargs") or {}).items()
                                         if k != "fused"}
        elif key == "_logger":
            continue
        else:
            value = getattr(model, key, None)
            if isinstance(value, np.generic):
                value = value.item()
        data[key] = value if is_json_serializable(value) else _serialised(value)
    params = model.get_parameters()
    for group in params.get("policy.optimizer", {}).get("param_groups", []):
        if "fused" in group:
            group["fused"] = None
    path = Path(path)
    save_to_zip_file(path, data=data, params=params, pytorch_variables={})
    return path
