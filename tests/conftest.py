"""Shared fixtures: the generated proto modules on the path, and a real cluster per test."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cluster import GEN_PYTHON, Cluster  # noqa: E402

sys.path.insert(0, str(GEN_PYTHON))


@pytest.fixture
def log_dir(tmp_path: Path) -> Path:
    """Where the processes of one test write their logs (shown when the test fails)."""
    return tmp_path


@pytest.fixture
def make_cluster(log_dir: Path, request):
    """Start a Cluster(log_dir, ...); every cluster made is stopped after the test."""
    made = []

    def make(**kw) -> Cluster:
        made.append(Cluster(log_dir, **kw))
        return made[-1]
    yield make
    for c in made:
        c.stop()
    if request.node.rep_call.failed if hasattr(request.node, "rep_call") else False:
        for log in sorted(log_dir.glob("*.log")):
            print(f"----- {log.name}\n{log.read_text(errors='replace')[-4000:]}")


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    rep = yield
    setattr(item, f"rep_{rep.when}", rep)
    return rep
