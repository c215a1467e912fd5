"""The service on a topology of network namespaces (topology.py): redis-server
(AOF, a password) and coordinator A on host a, coordinator B on host b, and
workers on w1 and w2 as a test adds them."""
import secrets
from pathlib import Path

import topology
from cluster import Cluster, Coordinator, RedisServer, make_tokens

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
