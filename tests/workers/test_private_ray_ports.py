"""A private Ray (``aiea serve``, ``aiea run``) beside a user's own ``ray start --head`` (issue 30 item 9).

The private instance used to bind Ray's fixed dashboard-agent port 52365, so a head the user started
afterwards on the same machine had no job agent and ``ray job submit`` failed with "No available
agent to submit job". Slow: it starts ``aiea serve`` (a private Ray) and a real head. The head is
stopped by its process group (never ``ray stop``, which would end every Ray on the machine).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_taken(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def stop_group(proc: subprocess.Popen, sig=signal.SIGTERM, wait: float = 30) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(wait)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


@pytest.mark.slow
def test_ray_job_submit_to_a_users_own_head_works_while_aiea_serve_runs(tmp_path):
    if port_taken(52365):
        pytest.skip("something on this machine already holds Ray's dashboard-agent port 52365")
    if shutil.which("ray", path=str(BIN)) is None:
        pytest.skip("no `ray` command in this environment")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(RAY_USAGE_STATS_ENABLED="0", PYTHONUNBUFFERED="1", AIEA_API_TOKEN="ports-test-token-0123456789")
    serve = subprocess.Popen([str(BIN / "aiea"), "serve", "--port", "0", "--archive", str(tmp_path / "archive"),
                              "--ray-cpus", "1"], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    head = None
    try:
        end = time.monotonic() + 240
        seen = []
        for line in serve.stdout:  # up once it says which Ray it uses (the private one is running by then)
            seen.append(line)
            if "aiea serve: Ray:" in line or time.monotonic() > end:
                break
        assert any("private local instance" in ln for ln in seen), "".join(seen)
        assert not port_taken(52365)  # the private Ray left Ray's fixed agent port free
        gcs, dash = free_port(), free_port()
        head_env = {**env, "RAY_AUTH_MODE": "token"}
        head = subprocess.Popen([str(BIN / "ray"), "start", "--head", f"--port={gcs}", f"--dashboard-port={dash}",
                                 "--dashboard-host=127.0.0.1", "--num-cpus=1", "--block",
                                 "--disable-usage-stats"], env=head_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True, cwd=tmp_path)
        out, ok, tries = "", False, 0
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not ok:  # the agent takes a while after `ray start` returns
            r = subprocess.run([str(BIN / "ray"), "job", "submit", "--address", f"http://127.0.0.1:{dash}",
                                "--", sys.executable, "-c", "print('hello from the job')"], env=head_env,
                               capture_output=True, text=True, timeout=180, cwd=tmp_path)
            out = r.stdout + r.stderr
            ok = r.returncode == 0 and "hello from the job" in out and re.search(r"succeeded", out, re.I) is not None
            tries += 1
            if not ok:
                time.sleep(5)
        assert ok, out[-3000:]
        print(f"ray job submit to the user's head succeeded on try {tries} while aiea serve ran")
        assert serve.poll() is None  # the coordinator kept running beside it
    finally:
        if head is not None:
            stop_group(head)
        stop_group(serve, signal.SIGINT)
