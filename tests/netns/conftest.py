"""Fixtures for the fault tests across network namespaces: a fresh topology per
test (topology.py) and the service on it (NetCluster). Where namespaces cannot
be made, every test here is skipped and the run's summary says why."""
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "service"))  # image_compare and the end-to-end helpers

import topology  # noqa: E402
from netcluster import REPORTS, NetCluster  # noqa: E402

UNAVAILABLE = topology.unavailable()


@pytest.fixture
def topo():
    if UNAVAILABLE:
        pytest.skip(f"network namespaces unavailable: {UNAVAILABLE}")
    topology.remove_stale()
    t = topology.Topology()
    yield t
    t.close()
    assert not t.leftovers(), f"namespaces or links left behind: {t.leftovers()}"


@pytest.fixture
def net(topo, log_dir, request):
    """The service on a fresh topology; every process stopped (by PID) before the namespaces go."""
    made = []

    def make(**settings) -> NetCluster:
        made.append(NetCluster(topo, log_dir, **settings))
        return made[-1]
    yield make
    for c in made:
        c.stop()
    if getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed:
        for log in sorted(log_dir.glob("*.log")):
            print(f"----- {log.name}\n{log.read_text(errors='replace')[-4000:]}")


def pytest_terminal_summary(terminalreporter):
    if UNAVAILABLE:
        terminalreporter.write_line(f"network-namespace fault tests SKIPPED: {UNAVAILABLE}", yellow=True)
    for line in REPORTS:
        terminalreporter.write_line(line)
