"""One writer per run: exclusivity, heartbeat, stale-lease takeover, lost-lease detection, release."""

import json
import subprocess
import threading
import time

import pytest

from aiea_service.archive import Lease, LeaseHeldError, LeaseLostError, RunWriter, lease_live, read_lease
from aiea_service.archive.lease import HOST, LeaseInfo
from tests.archive.helpers import real_row, snapshot


def forge(run_dir, **over) -> None:
    """Write a lease file as another writer would have left it."""
    now = time.time()
    info = dict(token="other", run_id="run-1", pid=1, host="elsewhere", boot_id=None, pid_start=None,
                acquired_at=now, heartbeat_at=now, duration_s=60.0)
    info.update(over)
    (run_dir / "lease.json").write_text(json.dumps(LeaseInfo(**info).to_json()))


def test_second_writer_is_refused_while_the_first_is_live(root, writer):
    with pytest.raises(LeaseHeldError, match=r"being written by pid \d+ \(this process\) on host"):
        RunWriter.open("run-1", root=root)
    info = read_lease(writer.paths.run_dir)
    assert (info.pid, info.host) == (writer.lease.info.pid, HOST) and lease_live(writer.paths.run_dir)
    writer.close()
    assert not (writer.paths.run_dir / "lease.json").exists() and not lease_live(writer.paths.run_dir)
    with RunWriter.open("run-1", root=root, heartbeat_thread=False) as again:
        assert again.lease.took_over is None


def test_live_lease_on_another_host_is_respected_until_it_expires(root, writer):
    run_dir = writer.paths.run_dir
    writer.close()
    forge(run_dir)
    with pytest.raises(LeaseHeldError, match="host elsewhere"):
        Lease.acquire(run_dir, "run-1", heartbeat_thread=False)
    forge(run_dir, heartbeat_at=time.time() - 61)
    lease = Lease.acquire(run_dir, "run-1", heartbeat_thread=False)
    assert lease.took_over.host == "elsewhere" and "heartbeat" in lease.took_over.stale_reason()
    lease.release()


@pytest.mark.parametrize("why, reason", [("dead pid", "no longer running"), ("zombie", "no longer running"),
                                         ("reused pid", "no longer running"), ("rebooted", "rebooted"),
                                         ("corrupt", "heartbeat")])
def test_stale_lease_on_this_host_is_taken_over(root, writer, why, reason):
    run_dir = writer.paths.run_dir
    writer.close()
    child = subprocess.Popen(["true"])
    if why == "dead pid":
        child.wait()
        forge(run_dir, host=HOST, pid=child.pid)
    elif why == "zombie":
        time.sleep(0.2)  # exited but not reaped: kill(pid, 0) still succeeds
        forge(run_dir, host=HOST, pid=child.pid)
    elif why == "reused pid":  # our own (live) pid, but a different process start time
        forge(run_dir, host=HOST, pid=writer.lease.info.pid, pid_start="1")
    elif why == "rebooted":
        forge(run_dir, host=HOST, pid=writer.lease.info.pid, boot_id="another-boot")
    else:
        (run_dir / "lease.json").write_text("{not json")
    try:
        lease = Lease.acquire(run_dir, "run-1", heartbeat_thread=False)
    finally:
        child.wait()
    assert reason in lease.took_over.stale_reason() and read_lease(run_dir).token == lease.info.token
    lease.release()


def test_only_one_of_many_contenders_takes_a_stale_lease(root, writer):
    run_dir = writer.paths.run_dir
    writer.close()
    forge(run_dir, heartbeat_at=time.time() - 100)
    barrier, won, lost = threading.Barrier(8), [], []

    def contend():
        barrier.wait()
        try:
            won.append(Lease.acquire(run_dir, "run-1", heartbeat_thread=False))
        except LeaseHeldError:
            lost.append(1)

    threads = [threading.Thread(target=contend) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(won) == 1 and len(lost) == 7
    won[0].release()


def test_heartbeat_thread_keeps_a_short_lease_alive(root):
    w = RunWriter.create("hb", {}, root=root, version="test", lease_s=0.4)
    first = w.lease.info.heartbeat_at
    time.sleep(0.7)
    assert read_lease(w.paths.run_dir).heartbeat_at > first
    with pytest.raises(LeaseHeldError):
        RunWriter.open("hb", root=root)
    w.close()
    assert read_lease(w.paths.run_dir) is None


def test_manual_heartbeat_renews(writer):
    before = read_lease(writer.paths.run_dir).heartbeat_at
    time.sleep(0.01)
    writer.heartbeat()
    assert read_lease(writer.paths.run_dir).heartbeat_at > before


def test_writer_whose_lease_was_taken_over_cannot_write(root):
    a = RunWriter.create("lost", {}, root=root, version="test", lease_s=0.2, heartbeat_thread=False)
    a.write_evaluations([real_row(0)])
    time.sleep(0.3)  # a stalls past its lease; b takes over
    b = RunWriter.open("lost", root=root, heartbeat_thread=False)
    before = snapshot(a.paths.run_dir)
    for act in (lambda: a.write_evaluations([real_row(1)]), lambda: a.set_status("running"), a.heartbeat):
        with pytest.raises(LeaseLostError):
            act()
    assert snapshot(a.paths.run_dir) == before
    a.close()  # must not remove b's lease
    assert read_lease(b.paths.run_dir).token == b.lease.info.token
    b.write_evaluations([real_row(1)])
    b.close()


def test_closed_writer_refuses_to_write(writer):
    writer.close()
    with pytest.raises(RuntimeError, match="closed"):
        writer.write_evaluations([real_row(0)])
    writer.close()  # twice is fine
