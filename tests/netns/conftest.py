"""Fixtures for the fault tests across network namespaces: a fresh topology per
test (topology.py) and the service on it (NetCluster). Where namespaces cannot
be made, every test here is skipped and the run's summary says why."""
import secrets
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "service"))  # image_compare and the end-to-end helpers

import topology  # noqa: E402
from cluster import Cluster, Coordinator, RedisServer, make_tokens  # noqa: E402

UNAVAILABLE = topology.unavailable()
REPORTS: list[str] = []  # lines for the run's summary (e.g. the latency overhead)

# Fixed ports: every host has ports of its own.
REDIS_PORT, HTTP_PORT, GRPC_PORT = 6379, 8080, 50051


class NetCluster(Cluster):
    """The service on the topology: redis-server (AOF, a password) and coordinator A
    on host a, coordinator B on host b; workers on w1 and w2 as a test adds them.
    HTTP helpers talk to `front` (A unless a test moves it)."""

    def __init__(self, topo: topology.Topology, log_dir: Path, **settings):
        self.topo, self.log_dir = topo, log_dir
        self.tokens_file, self.tokens = make_tokens(log_dir)
        settings.setdefault("tokens_file", self.tokens_file)
        self.redis, self.coordinators, self.workers = None, [], []
        try:
            self.redis = RedisServer(log_dir, appendonly=True, password=secrets.token_hex(16),
                                     host=topo.addr["a"], port=REDIS_PORT, netns=topo.ns("a"))
            for host in ("a", "b"):
                self.coordinators.append(Coordinator(self.redis.url, log_dir, host=topo.addr[host],
                                                     netns=topo.ns(host), http_port=HTTP_PORT,
                                                     grpc_port=GRPC_PORT, **settings))
        except BaseException:
            self.stop()
            raise
        self.a, self.b = self.coordinators
        self.front = self.a

    @property
    def url(self) -> str:
        return self.front.url

    def add_worker(self, host: str, coordinator=None, **kw):
        kw.setdefault("name", host)
        return super().add_worker(coordinator, netns=self.topo.ns(host), **kw)

    def stop(self) -> None:
        for p in self.workers + self.coordinators + ([self.redis] if self.redis else []):
            p.stop()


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
