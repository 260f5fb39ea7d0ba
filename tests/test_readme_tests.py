"""README's test commands: the full suite is what CI (.ci/run) runs, both tiers; the fast tier is the
`slow` marker pyproject.toml registers, left out."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FULL = '.venv/bin/python -m pytest -q'
SETUP_AND_FULL = f'python3 -m venv .venv && .venv/bin/pip install -q -e ".[dev]" && {FULL}'


def test_ci_runs_readmes_full_suite_and_readme_gives_the_fast_tier():
    readme = (ROOT / "README.md").read_text()
    ci_pytest = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
                 if "pytest" in ln and not ln.lstrip().startswith("#")]
    assert ci_pytest == [SETUP_AND_FULL]  # every test, no marker left out
    assert f"`{SETUP_AND_FULL}`" in readme and f"`{FULL}`" in readme
    assert f'`{FULL} -m "not slow"`' in readme
    pytest_ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert any(m.startswith("slow:") for m in pytest_ini["markers"]) and "--strict-markers" in pytest_ini["addopts"]
