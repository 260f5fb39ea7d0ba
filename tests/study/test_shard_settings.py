"""Committed shards must agree with the study's settings; a field added to the study since (left at
None: RunConfig's default) does not set an older shard apart, a changed one does."""

import json

import pytest

from aiea_service.study.export import FORMAT, ShardError, read_committed
from aiea_service.study.spec import load_study


def _shard(folder, settings: dict) -> None:
    meta = {"format": FORMAT, "study": "paper-walker16", "engine": "batched/sb3/kernel", "code_version": "v",
            "settings": settings, "seeds": [8], "members": {}, "rows": 0, "exported_at": "now"}
    (folder / "shard-s8.json").write_text(json.dumps(meta))


def test_a_field_added_since_at_its_default_matches_a_changed_one_does_not(tmp_path):
    spec = load_study("paper-walker16")
    now = spec.model_dump(mode="json", exclude={"concurrent"})
    assert now["ppo"] is None  # the field the committed shard-s8.json predates
    _shard(tmp_path, {k: v for k, v in now.items() if k != "ppo"})
    with pytest.raises(FileNotFoundError):  # past the settings check: it goes on to read the rows
        read_committed(spec, tmp_path)
    _shard(tmp_path, {**now, "pop_size": 8})
    with pytest.raises(ShardError, match=r"other study settings .*\(pop_size\)"):
        read_committed(spec, tmp_path)
    _shard(tmp_path, {**now, "ppo": {"learning_rate": 0.001}})
    with pytest.raises(ShardError, match=r"\(ppo\)"):
        read_committed(spec, tmp_path)
