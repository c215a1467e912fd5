"""A small network of test hosts in Linux network namespaces, for fault tests.

    host (this process, the root namespace) --+
    a:  redis-server and coordinator A -------+
    b:  coordinator B ------------------------+-- br0, a bridge in namespace `sw`
    w1: a worker -----------------------------+
    w2: a worker -----------------------------+

Each host is a namespace with one veth link whose other end is a port of the
bridge, and an address of a /24 in 10.0.0.0/8 that nothing on this machine
routes yet. Servers bind those addresses; the test itself reaches them from
the root namespace through its own port on the bridge. `partition(host)` takes
that host's bridge port down (a pulled cable: the host's own link stays up and
loses every packet) and `heal(host)` brings it back.

Everything is made with `ip` (iproute2) and removed by `close()`: deleting a
namespace deletes the links in it, and a veth pair goes with either end. The
names carry this process's PID, so concurrent runs never meet, and
`remove_stale()` deletes what a run that died left behind.
"""
import atexit
import os
import random
import re
import shutil
import subprocess
from pathlib import Path

HOSTS = ("a", "b", "w1", "w2")
PREFIX = "snell-t"  # namespaces: snell-t<pid>-<host>, snell-t<pid>-sw; root link: snt<pid>


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    run = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    if check and run.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {run.stderr.strip()}")
    return run


def unavailable() -> str | None:
    """Why namespaces cannot be made here (not root, no ip, kernel refuses), or None."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add); these fault tests run as root, as CI does"
    if shutil.which("ip") is None:
        return "no `ip` command (Debian package iproute2)"
    probe = f"{PREFIX}{os.getpid()}-probe"
    made = _ip("netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    try:
        bridge = _ip("-n", probe, "link", "add", "br0", "type", "bridge", check=False)
        if bridge.returncode != 0:
            return f"cannot make a bridge in a namespace: {bridge.stderr.strip()}"
    finally:
        _ip("netns", "del", probe, check=False)
    return None


def remove_stale() -> None:
    """Delete namespaces and root links of earlier runs whose process is gone."""
    listed = _ip("netns", "list", check=False).stdout
    for name in re.findall(rf"^({PREFIX}(\d+)-\S+)", listed, re.M):
        if not Path(f"/proc/{name[1]}").exists():
            _ip("netns", "del", name[0], check=False)
    for link, pid in re.findall(r"^\d+: (snt(\d+))[@:]", _ip("-o", "link", "show", check=False).stdout, re.M):
        if not Path(f"/proc/{pid}").exists():
            _ip("link", "del", link, check=False)


def _free_subnet() -> str:
    """A 10.x.y.0/24 that no route of the root namespace covers except the default."""
    routes = _ip("-4", "route", "show", "table", "all", check=False).stdout
    for _ in range(100):
        net = f"10.{random.randint(64, 250)}.{random.randint(1, 254)}"
        probe = _ip("-4", "route", "get", f"{net}.1", check=False).stdout
        if net + "." not in routes and (" via " in probe or "unreachable" in probe or not probe):
            return net
    raise RuntimeError("no free 10.x.y.0/24 for the test network")


class Topology:
    def __init__(self):
        self.tag = f"{PREFIX}{os.getpid()}"
        self.root_link = f"snt{os.getpid()}"
        self.net = _free_subnet()
        self.addr = {"host": f"{self.net}.1", **{h: f"{self.net}.{i + 2}" for i, h in enumerate(HOSTS)}}
        self.made: list[str] = []
        atexit.register(self.close)  # if the run is interrupted before the fixture's teardown
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def ns(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def _build(self) -> None:
        sw = self.ns("sw")
        self._add_ns(sw)
        _ip("-n", sw, "link", "add", "br0", "type", "bridge")
        _ip("-n", sw, "link", "set", "br0", "up")
        for host in HOSTS:
            ns = self.ns(host)
            self._add_ns(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            # One end is the host's port on the bridge, the other the host's eth0.
            _ip("-n", sw, "link", "add", "name", self.port(host), "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", ns, "addr", "add", f"{self.addr[host]}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            self._plug(host)
        _ip("link", "add", "name", self.root_link, "type", "veth", "peer", "name", self.port("host"), "netns", sw)
        self.made.append(self.root_link)
        _ip("addr", "add", f"{self.addr['host']}/24", "dev", self.root_link)
        _ip("link", "set", self.root_link, "up")
        self._plug("host")

    def _add_ns(self, name: str) -> None:
        _ip("netns", "add", name)
        self.made.append(name)

    @staticmethod
    def port(host: str) -> str:
        """The name of a host's port on the bridge (in namespace sw)."""
        return f"port-{host}"

    def _plug(self, host: str) -> None:
        _ip("-n", self.ns("sw"), "link", "set", self.port(host), "master", "br0", "up")

    def partition(self, host: str) -> None:
        """Cut a host off the network: its bridge port goes down, its packets are lost."""
        _ip("-n", self.ns("sw"), "link", "set", self.port(host), "down")

    def heal(self, host: str) -> None:
        _ip("-n", self.ns("sw"), "link", "set", self.port(host), "up")

    def close(self) -> None:
        """Delete what was made, newest first; safe to call twice and after a failed build."""
        for name in reversed(self.made):
            if name == self.root_link:
                _ip("link", "del", name, check=False)
            else:
                _ip("netns", "del", name, check=False)
        self.made.clear()

    def leftovers(self) -> list[str]:
        """Namespaces and links of this topology still present (none after close())."""
        names = _ip("netns", "list", check=False).stdout
        links = _ip("-o", "link", "show", check=False).stdout
        return [n for n in re.findall(rf"^({self.tag}-\S+)", names, re.M)] + \
            ([self.root_link] if re.search(rf"^\d+: {self.root_link}[@:]", links, re.M) else [])
