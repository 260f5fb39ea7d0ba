import pytest

from aiea_service.archive import RunWriter


@pytest.fixture
def root(tmp_path):
    return tmp_path / "runs"


@pytest.fixture
def writer(root):
    w = RunWriter.create("run-1", {"task": "Walker-v0", "algorithm": "aiea", "seed": 7}, root=root,
                         version="test", heartbeat_thread=False)
    yield w
    w.close()
