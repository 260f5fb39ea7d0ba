"""One settings class for the coordinator (api/settings.py): `aiea serve` and `python -m api.serve` take the
same flags, each flag is an environment variable, a flag wins over its variable, a bad value is one line."""

from __future__ import annotations

import argparse
import os

import pytest

from api import serve as serve_module
from api.settings import Settings, add_arguments, env_name, flag_name, from_args


def aiea_serve_parser() -> argparse.ArgumentParser:
    from aiea_service.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices["serve"]


def options(parser: argparse.ArgumentParser) -> dict[str, str]:
    return {s: a.dest for a in parser._actions for s in a.option_strings if s not in ("-h", "--help")}


@pytest.fixture
def clean_env(monkeypatch):
    """No AIEA_* variable of the settings (nor RAY_ADDRESS) from the machine or conftest."""
    for name in Settings.model_fields:
        monkeypatch.delenv(env_name(name), raising=False)
    monkeypatch.delenv("AIEA_ALLOWED_HOSTS", raising=False)
    return monkeypatch


def test_both_commands_take_the_same_flags_one_per_setting():
    cli, module = options(aiea_serve_parser()), options(serve_module.build_parser())
    assert cli == module
    # every setting is a flag but the token (issue 30: a command line is world-readable), which --token refuses
    assert set(cli.values()) - {"_token_flag"} == set(Settings.model_fields) - {"token"}
    for old in ("--host", "--port", "--archive", "--token-file", "--max-concurrent", "--ray-cpus", "--demo",
                "--allowed-host", "--max-pending", "--access-log"):  # the flags either command had
        assert old in cli, old


def test_defaults_are_the_contracts(clean_env):
    from workers.manager import MAX_PENDING

    s = Settings()
    assert (s.host, s.port, str(s.archive), s.token, s.max_concurrent) == ("127.0.0.1", 8000, "aiea-runs", None, 2)
    assert s.max_pending == MAX_PENDING == 32 and s.allowed_hosts == () and not s.access_log and not s.demo
    # docs/api-contract.md: 4 animations at once, 256 streams (32 per client), 64 KiB bodies
    assert (s.frame_jobs, s.max_streams, s.max_streams_per_client, s.max_body_size) == (4, 256, 32, 64 * 1024)


def test_flags_are_environment_variables_and_win_over_them(clean_env, tmp_path):
    parser = aiea_serve_parser()
    clean_env.setenv("AIEA_PORT", "9001")
    clean_env.setenv("AIEA_MAX_PENDING", "3")
    clean_env.setenv("AIEA_API_TOKEN", "  from-env ")
    clean_env.setenv("AIEA_ALLOWED_HOSTS", "a.example, *.b.example,")
    clean_env.setenv("AIEA_ACCESS_LOG", "1")
    clean_env.setenv("AIEA_ARCHIVE", str(tmp_path))
    clean_env.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    s = from_args(parser.parse_args([]))
    assert (s.port, s.max_pending, s.token, s.access_log, s.archive) == (9001, 3, "from-env", True, tmp_path)
    assert s.allowed_hosts == ("a.example", "*.b.example") and s.ray_address == "10.0.0.1:6379"
    token_file = tmp_path / "token"
    token_file.write_text("flag-token-0123456789\n")
    s = from_args(parser.parse_args(["--port", "9002", "--token-file", str(token_file), "--allowed-host",
                                     "c.example", "--allowed-host", "d.example", "--archive", "elsewhere"]))
    assert (s.port, s.token, str(s.archive)) == (9002, "flag-token-0123456789", "elsewhere")
    assert s.allowed_hosts == ("a.example", "*.b.example", "c.example", "d.example")  # added to the variable's
    assert "from-env" not in repr(s) and "flag-token" not in repr(s)  # the token stays out of logs
    for name in Settings.model_fields:  # each variable is AIEA_ + the setting, but the two that kept their names
        assert env_name(name) == {"token": "AIEA_API_TOKEN", "ray_address": "RAY_ADDRESS"}.get(
            name, "AIEA_" + name.upper())
        assert name == "token" or flag_name(name) in options(parser)


def test_an_empty_token_is_no_token(clean_env):
    clean_env.setenv("AIEA_API_TOKEN", "   ")
    assert Settings().token is None  # generated at start, as before


@pytest.mark.parametrize(("argv", "env", "says"), [
    (["--port", "70000"], {}, "--port (AIEA_PORT): Input should be less than or equal to 65535"),
    (["--max-concurrent", "0"], {}, "--max-concurrent (AIEA_MAX_CONCURRENT): Input should be greater than"),
    (["--max-pending", "-1"], {}, "--max-pending (AIEA_MAX_PENDING)"),
    ([], {"AIEA_RAY_CPUS": "lots"}, "--ray-cpus (AIEA_RAY_CPUS): Input should be a valid integer"),
])
def test_a_bad_setting_is_one_line_from_either_command(clean_env, tmp_path, capsys, argv, env, says):
    from aiea_service import cli

    for k, v in env.items():
        clean_env.setenv(k, v)
    archive = ["--archive", str(tmp_path / "a")]
    assert cli.main(["serve", *argv, *archive]) == 2
    assert serve_module.main([*argv, *archive]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all(ln.startswith("aiea: error: ") and says in ln for ln in lines), lines
    assert not (tmp_path / "a").exists()  # refused before anything started


def test_serve_gets_the_settings_of_the_command_line(clean_env, tmp_path, monkeypatch):
    """`aiea serve --token-file F --ray-address A` builds the server with those settings and joins A (Ray and
    workers.cluster read RAY_ADDRESS); the server itself is stood in for."""
    from aiea_service import cli

    seen = []

    def fake_make_server(settings, **kwargs):
        seen.append((settings, os.environ.get("RAY_ADDRESS")))
        raise serve_module.ServeError("stopped by the test")

    monkeypatch.setenv("RAY_ADDRESS", "")  # restored after the test (serve exports the flag's value)
    monkeypatch.setattr(serve_module, "make_server", fake_make_server)
    monkeypatch.setattr(serve_module, "configure_logging", lambda: None)
    (tmp_path / "token").write_text("T-0123456789abcdef")
    argv = ["--token-file", str(tmp_path / "token"), "--ray-address", "127.0.0.1:6390", "--max-concurrent", "3",
            "--archive", str(tmp_path)]
    assert cli.main(["serve", *argv]) == 2
    assert serve_module.main(argv) == 2
    assert len(seen) == 2 and seen[0] == seen[1]
    settings, address = seen[0]
    assert (settings.token, settings.max_concurrent, settings.archive, address) == ("T-0123456789abcdef", 3, tmp_path,
                                                                                     "127.0.0.1:6390")


def test_the_parser_adds_no_defaults():
    """An absent flag is None in the namespace, so the variable (or the default) applies."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert all(v is None for v in vars(parser.parse_args([])).values())
