"""One algorithm registry: the config's allowed values, the CLI help, the study's sets and labels,
the cost estimate's and the accuracy report's sets all derive from it (and say the same as before)."""

import pytest
from pydantic import ValidationError

from aiea_service.config import ALGORITHMS, RunConfig
from aiea_service.evolution import registry


def test_config_values_are_the_registry():
    schema = RunConfig.model_json_schema()["properties"]
    assert tuple(schema["algorithm"]["enum"]) == ALGORITHMS == registry.NAMES == tuple(registry.ALGORITHMS)
    assert schema["variant"]["enum"] == ["paper", "code", "mutants"] == list(registry.VARIANTS)
    *others, last = (f"'{n}'" for n in registry.NAMES)
    with pytest.raises(ValidationError, match=f"Input should be {', '.join(others)} or {last}"):
        RunConfig(task="Walker-v0", algorithm="cmaes")
    with pytest.raises(ValidationError, match=r"algorithm 'bo' has no variant 'code' \(it has paper \| mutants\)"):
        RunConfig(task="Walker-v0", algorithm="bo", variant="code")


def test_cli_help_lists_the_registry(capsys):
    from aiea_service.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"{' | '.join(registry.NAMES)} (any case; default aiea)" in out


def test_study_and_accuracy_sets_are_the_registry():
    from typing import get_args

    from aiea_service.evolution.accuracy import INHERITANCE_ALGORITHMS
    from aiea_service.study import estimate, report, spec

    assert spec.SURROGATE_ALGORITHMS == ("aiea", "aiea-noe", "aieac", "bo", "rfea") == registry.names("uses_surrogate")
    assert get_args(spec.Algorithm) == registry.NAMES
    assert estimate.INHERITANCE == INHERITANCE_ALGORITHMS == ("aiea", "aiea-noe", "aieac")
    assert report.NAMES == {"aiea": "AIEA", "aiea-noe": "AIEA-noE", "aieac": "AIEAC", "ga": "GA", "gac": "GAC",
                            "bo": "BO", "rfea": "RFEA"}
    assert registry.names("keeps_population") == ("ga", "gac", "rfea")


def test_every_entry_asks_and_tells_over_its_own_frozen_state():
    import dataclasses

    for a in registry.ALGORITHMS.values():
        state = a.init()
        assert dataclasses.is_dataclass(state) and state.__dataclass_params__.frozen, a.name
        with pytest.raises(dataclasses.FrozenInstanceError):
            state.generation = 3
        params = a.params(RunConfig(task="Walker-v0", algorithm=a.name, max_evals=30), rollout=None)
        assert params.__dataclass_params__.frozen, a.name


def test_both_stores_are_stores():
    from aiea_service.evolution.memory_store import MemoryStore
    from aiea_service.evolution.run import Store
    from aiea_service.runs import ArchiveStore

    assert isinstance(MemoryStore(), Store)
    assert all(callable(getattr(ArchiveStore, m)) for m in ("candidates_written", "write_candidates", "write_real",
                                                              "load", "write_audit", "audited"))
    assert not isinstance(object(), Store)
