"""Item 6 for real: the private Ray's GCS is killed under a coordinator's RunManager; the process survives
Ray's own 60 s exit, the keeper restarts Ray, and Ray works again. Runs in a subprocess (one Ray per
process, and the kill must not touch this test process's Ray)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent('''
    import logging, os, signal, sys, time
    from pathlib import Path
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    os.environ.pop("RAY_ADDRESS", None)
    from workers.manager import RunManager
    from workers import cluster

    m = RunManager(sys.argv[1], max_concurrent=1, ray_options={"local_cpus": 1})
    keeper = m._keeper
    assert keeper.ready(), keeper.status
    first = keeper.gcs_address
    assert first.startswith("127.0.0.1:"), first  # item 9: loopback only
    session = cluster.private_session_dir()
    gcs = [p for p in cluster._session_processes(session)
           if b"gcs_server" in Path(f"/proc/{p}/cmdline").read_bytes()]
    assert len(gcs) == 1, gcs
    os.kill(gcs[0], signal.SIGKILL)  # the GCS of the instance this process started
    t0 = time.monotonic()
    while keeper.status != "lost" and time.monotonic() - t0 < 60:
        time.sleep(0.1)
    assert keeper.status in ("lost", "unreachable", "connected"), keeper.status
    while not (keeper.ready() and keeper.gcs_address != first) and time.monotonic() - t0 < 240:
        time.sleep(0.5)
    assert keeper.ready() and keeper.gcs_address != first, (keeper.status, keeper.reason)
    import ray
    assert ray.get(ray.remote(lambda: 41 + 1).remote(), timeout=120) == 42
    time.sleep(max(0.0, 65 - (time.monotonic() - t0)))  # past Ray's own exit-after-60-s on a lost GCS
    m.close(timeout=30)
    print("RECOVERED", round(time.monotonic() - t0, 1))
''')


@pytest.mark.slow
def test_private_ray_gcs_killed_is_restarted(tmp_path):
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True, timeout=420)
    assert r.returncode == 0 and "RECOVERED" in r.stdout, (r.stdout[-3000:], r.stderr[-6000:])
    log = r.stderr
    for step in ("Ray: lost", "interrupting 0 run", "shutting down", "reconnecting", "Ray: connected"):
        assert step in log, (step, log[-4000:])
