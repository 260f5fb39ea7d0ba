"""The private Ray session's record is written even into an archive folder that does not exist yet
(`aiea study run ... --archive NEW_DIR` failed on its first write before the fix)."""

import json

from workers import cluster


def test_record_session_creates_the_archive_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "private_session_dir", lambda: "/tmp/ray/session_x")
    record = tmp_path / "new-archive" / ".coordinator-ray.json"
    cluster.record_session(record)
    assert json.loads(record.read_text())["session_dir"] == "/tmp/ray/session_x"
