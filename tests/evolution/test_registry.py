"""One algorithm registry: the config's allowed values, the CLI help, the study's sets and labels,
the cost estimate's and the accuracy report's sets all derive from it (and say the same as before)."""

import re

import pytest
from pydantic import ValidationError

from aiea_service.config import RunConfig
from aiea_service.evolution import registry


def test_config_values_are_the_registry():
    schema = RunConfig.model_json_schema()["properties"]
    assert tuple(schema["algorithm"]["enum"]) == registry.names() == tuple(registry.ALGORITHMS)
    assert schema["variant"]["enum"] == ["paper", "code", "mutants"] == list(registry.variants())
    with pytest.raises(ValidationError, match=re.escape(f"unknown algorithm 'cmaes'; one of {' | '.join(registry.names())}")):
        RunConfig(task="Walker-v0", algorithm="cmaes")
    with pytest.raises(ValidationError, match=r"algorithm 'bo' has no variant 'code' \(it has paper \| mutants\)"):
        RunConfig(task="Walker-v0", algorithm="bo", variant="code")


def test_cli_help_lists_the_registry(capsys):
    from aiea_service.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"{' | '.join(registry.names())} (any case; default aiea)" in out


def test_the_entries_say_what_the_paper_says():
    """The flags the study, estimate and accuracy audit read, now derived from ``audit_scores``."""
    assert registry.names("uses_surrogate") == ("aiea", "aiea-noe", "aieac", "bo", "rfea")
    assert registry.names("scored_by_inheritance") == ("aiea", "aiea-noe", "aieac")
    assert {a.name: a.audit_scores for a in registry.ALGORITHMS.values()} == {
        "aiea": "inheritance", "aiea-noe": "inheritance", "aieac": "inheritance", "ga": None, "gac": None,
        "bo": "gp", "rfea": "forest"}
    assert registry.names("audit_extras") == ("aiea", "aiea-noe", "aieac")  # Fig. 13's forest, Eq. 7's readings
    assert {a.name: a.label for a in registry.ALGORITHMS.values()} == {
        "aiea": "AIEA", "aiea-noe": "AIEA-noE", "aieac": "AIEAC", "ga": "GA", "gac": "GAC", "bo": "BO", "rfea": "RFEA"}
    colours = [a.colour for a in registry.ALGORITHMS.values()]
    assert len(set(colours)) == len(colours)  # one line each in a chart


def test_register_refuses_what_would_break_a_run_id_or_a_chart():
    aiea = registry.ALGORITHMS["aiea"]
    import dataclasses

    for bad, words in [(dict(), "already registered"), (dict(name="My-Algo"), "lower case"),
                       (dict(name="a--b"), "no '--'"), (dict(name="x", colour="blue"), "not #rrggbb"),
                       (dict(name="x", variants=()), "at least one variant")]:
        with pytest.raises(ValueError, match=words):
            registry.register(dataclasses.replace(aiea, **bad))
    assert "x" not in registry.ALGORITHMS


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
