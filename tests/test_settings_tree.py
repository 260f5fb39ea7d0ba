"""One settings tree, stored whole: RunConfig's ``ppo`` part, the resolved manifest, flags derived from it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.dataset as ds
import pytest

from aiea_service.cli.config_flags import OWN_FLAGS
from aiea_service.config import STORED_DEFAULTS, RunConfig, stored_config
from aiea_service.control.ppo import PPOSettings
from aiea_service.control.ppo_config import PPOHyper
from aiea_service.runs import create_run, resume_run, start_run
from aiea_service.study.spec import StudySpec
from aiea_service.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]


def test_stored_defaults_name_every_learner_setting():
    """A PPOHyper field added without its old value here would let an old run resume with today's default."""
    assert set(STORED_DEFAULTS["ppo"]) == set(PPOHyper.model_fields)
    PPOHyper(**STORED_DEFAULTS["ppo"])  # valid values


def test_old_manifest_reads_with_the_settings_it_was_made_under():
    old = {"task": "Walker-v0", "algorithm": "ga", "seed": 1, "pop_size": 4, "max_evals": 8, "ppo_updates": 3}
    cfg = stored_config(old)
    assert cfg.ppo.model_dump() == {**STORED_DEFAULTS["ppo"], "hidden": (64, 64)}
    assert (cfg.ppo_engine, cfg.ppo_rollout) == ("sb3", "numpy")
    partial = stored_config({**old, "ppo": {"learning_rate": 1e-3}})  # a field stored, the others as of old
    assert partial.ppo.learning_rate == 1e-3 and partial.ppo.n_epochs == STORED_DEFAULTS["ppo"]["n_epochs"]


def test_manifest_stores_the_resolved_tree(tmp_path):
    cfg = RunConfig(task="Walker-v0", algorithm="ga", pop_size=2, ppo={"learning_rate": 1e-3}, run_id="m")
    create_run(cfg, tmp_path, heartbeat_thread=False).close()
    stored = json.loads((tmp_path / "m" / "manifest.json").read_text())["config"]
    task = get_task("Walker-v0")
    assert stored["max_evals"] == task.budget and stored["ppo_updates"] == task.max_steps  # not None
    assert set(stored["ppo"]) == set(PPOHyper.model_fields) and stored["ppo"]["learning_rate"] == 1e-3
    assert stored_config(stored) == cfg.resolved()


def test_learner_reads_every_setting_from_the_tree():
    cfg = RunConfig(task="Walker-v0", ppo={"n_epochs": 2, "hidden": (32, 16), "gamma": 0.9}, ppo_flavor="evogym")
    s = cfg.ppo_settings()
    assert all(getattr(s, k) == v for k, v in cfg.ppo.model_dump().items())
    assert (s.engine, s.rollout, s.flavor, s.n_epochs, s.hidden) == ("batched", "kernel", "evogym", 2, (32, 16))
    # PPOSettings made by hand trains what a new run trains: its defaults are the tree's
    plain, run = PPOSettings(), RunConfig(task="Walker-v0")
    assert all(getattr(plain, k) == v for k, v in run.ppo.model_dump().items())
    assert (plain.engine, plain.rollout, plain.flavor) == (run.ppo_engine, run.ppo_rollout, run.ppo_flavor)


def test_every_setting_has_a_flag_and_reaches_the_config(tmp_path, capsys):
    from aiea_service.cli.parser import build_parser
    from aiea_service.cli.run_commands import _config_from_args

    help_text = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    for name in RunConfig.model_fields:
        if name not in OWN_FLAGS:
            assert f"--{name.replace('_', '-')} " in help_text, name
    for name in PPOHyper.model_fields:
        assert f"--ppo-{name.replace('_', '-')} " in help_text, name
    args = build_parser().parse_args(["run", "--task", "Walker-v0", "--ppo-learning-rate", "1e-3", "--ppo-hidden",
                                      "32,32", "--ppo-clip-range-vf", "none", "--ppo-normalize-reward", "false",
                                      "--error-reading", "additive", "--ppo-flavor", "evogym", "--pop-size", "4"])
    cfg = _config_from_args(args)
    assert (cfg.ppo.learning_rate, cfg.ppo.hidden, cfg.ppo.clip_range_vf, cfg.ppo.normalize_reward) == \
        (1e-3, (32, 32), None, False)
    assert (cfg.error_reading, cfg.ppo_flavor, cfg.pop_size) == ("additive", "evogym", 4)
    assert cfg.ppo.n_epochs == PPOHyper().n_epochs  # a flag left out: the model's default


def test_bad_setting_flag_is_one_line(capsys):
    from aiea_service.cli import main

    assert main(["run", "--task", "Walker-v0", "--ppo-gamma", "2", "--local"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("aiea: error: ppo-gamma:") and "less than or equal to 1" in err


def test_study_file_takes_the_ppo_part():
    spec = StudySpec(name="t", tasks=("Walker-v0",), algorithms=("aiea", "ga"), seeds=(0,),
                     ppo={"learning_rate": 1e-3})
    assert {m.ppo.learning_rate for m in spec.members()} == {1e-3}
    plain = StudySpec(name="t", tasks=("Walker-v0",), algorithms=("ga",), seeds=(0,))
    assert plain.members()[0].ppo == PPOHyper() and plain.members()[0].ppo_engine == RunConfig.model_fields[
        "ppo_engine"].default


# Resumes run B in a process whose code default of the learning rate differs (a default changed in
# code); also starts run C there from the same config, to show the changed default changes training.
CHANGED_DEFAULT = r"""
import json, sys
from aiea_service.control import ppo_config
ppo_config.PPOHyper.model_fields["learning_rate"].default = 0.05
ppo_config.PPOHyper.model_rebuild(force=True)
from aiea_service.config import RunConfig
from aiea_service.runs import resume_run, start_run
assert RunConfig(task="Walker-v0").ppo.learning_rate == 0.05
cfg = RunConfig(**json.loads(sys.argv[2]))
resume_run("b", sys.argv[1])
start_run(cfg.model_copy(update={"run_id": "c"}), sys.argv[1])
"""


def _rewards(root, run_id) -> list:
    t = ds.dataset(Path(root) / run_id / "evaluations").to_table().to_pylist()
    return sorted((r["eval_id"], r["real_reward"]) for r in t if r["kind"] == "real")


@pytest.mark.slow  # real PPO in this process and in a subprocess
def test_default_changed_in_code_resumed_run_trains_as_before(tmp_path):
    cfg = RunConfig(task="Walker-v0", algorithm="ga", seed=3, pop_size=2, max_evals=4, ppo_updates=3, ppo_steps=16,
                    eval_every=1, ppo_rollout="numpy")
    start_run(cfg.model_copy(update={"run_id": "a"}), tmp_path)  # uninterrupted, today's defaults
    events: list = []
    start_run(cfg.model_copy(update={"run_id": "b"}), tmp_path, on_progress=events.append,
              should_stop=lambda: any(e.get("event") == "generation" for e in events))
    assert len(_rewards(tmp_path, "b")) == 2  # stopped after generation 0
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-c", CHANGED_DEFAULT, str(tmp_path), cfg.model_dump_json(exclude={"ppo"})],
                   env=env, cwd=ROOT, check=True, capture_output=True, timeout=600)
    assert _rewards(tmp_path, "c") != _rewards(tmp_path, "a")  # the changed default does change a new run
    assert _rewards(tmp_path, "b") == _rewards(tmp_path, "a")  # ... and not the stored one
    assert resume_run("b", tmp_path).status == "completed"
