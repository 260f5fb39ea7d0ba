"""The testbed (deploy/testbed/): a head and two workers on separate network hosts, one short fault.

Needs root, `ip netns`, `unshare` and `nsenter` (skipped otherwise). The whole scenario table is
benchmarks/testbed_faults.py; this runs the cheapest one: a worker's link cut for 5 s while it
trains a run launched over REST from the root namespace, and the archive check after it.
"""

import os
import sys
from pathlib import Path

import pytest

TESTBED = Path(__file__).resolve().parents[2] / "deploy" / "testbed"
sys.path.insert(0, str(TESTBED))

import testbed  # noqa: E402

WHY = testbed.have_privileges()


def test_a_machine_without_root_gets_a_reason(monkeypatch):
    monkeypatch.setattr(testbed.os, "geteuid", lambda: 1000)
    assert testbed.have_privileges() == "the testbed needs root (network and mount namespaces)"


def test_an_environment_under_tmp_gets_a_reason(monkeypatch):
    """Each host mounts its own /tmp: a checkout (and its venv) there is invisible inside the hosts."""
    monkeypatch.setattr(testbed.os, "geteuid", lambda: 0)
    monkeypatch.setattr(testbed, "VENV_BIN", testbed.Path("/tmp/clone/.venv/bin"))
    why = testbed.have_privileges()
    assert why is not None and "under /tmp" in why, why


@pytest.mark.slow
@pytest.mark.skipif(WHY is not None, reason=f"testbed unavailable: {WHY}")
def test_link_cut_on_separate_hosts_loses_nothing_and_goes_on():
    import scenarios

    tiny = {"task": "Walker-v0", "algorithm": "aiea", "seed": 3, "pop_size": 2, "max_evals": 3, "ppo_updates": 2,
            "ppo_steps": 32, "eval_every": 2}
    saved = dict(scenarios.CONFIG)
    scenarios.CONFIG.clear()
    scenarios.CONFIG.update(tiny)
    before = bool(os.environ.get("AIEA_TESTBED_RAY_DEFAULTS"))
    tb = testbed.Testbed(workers=2, system_config=None if before else testbed.FAST_DETECTION,
                         deadline_factor=0 if before else None, log=lambda *a: None)
    try:
        tb.up()
        assert tb.sees_archive("head")
        assert not tb.sees_archive("w1") and not tb.sees_archive("w2")  # no shared filesystem
        row = scenarios.s_cut(tb, None, 25)
    finally:
        tb.close()
        scenarios.CONFIG.clear()
        scenarios.CONFIG.update(saved)
    a = row["archive"]
    assert a["status"] == "completed" and a["exactly_once"] and a["all_ok"] and a["verify_rc"] == 0, row
    assert a["rows_lost"] == 0 and a["duplicates"] == 0
    assert row["go_on_after_fault_s"] is not None and row["go_on_after_fault_s"] <= 60, row
    assert not [n for n in testbed.sh("ip", "netns", "list").stdout.split() if n.startswith(tb.tag)]  # cleaned up
