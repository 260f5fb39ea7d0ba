"""Adam's epsilon is EvoGym's 1e-5 on both optimizer paths (issue 11, item 1).

SB3 sets eps=1e-5 only when ``optimizer_kwargs`` is None; passing ``fused=True`` alone used to
leave torch's default 1e-8 on the fused (default) path.
"""

import numpy as np
import pytest

from aiea_service.control.ppo import PPOSettings, build_model

BODY = np.array([[3, 3, 3, 3, 3]] * 2 + [[3, 0, 0, 0, 3]] * 3, dtype=np.int8)


@pytest.mark.parametrize("fused", [True, False])
def test_adam_eps_is_1e_5_on_fused_and_plain_paths(fused):
    model, _ = build_model("Walker-v0", BODY, PPOSettings(updates=1, n_steps=16, fused_adam=fused), seed=0)
    groups = model.policy.optimizer.param_groups
    assert all(g["eps"] == 1e-5 for g in groups)
    assert all(bool(g.get("fused")) == fused for g in groups)
