"""Fixtures of the viewer tests: one real cluster (redis-server, a coordinator
serving web/, two snell-worker processes) for the module, and Debian's Chromium."""
from pathlib import Path

import pytest

from cluster import Cluster
from viewer_browser import chromium

WORKERS = 2


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    log_dir: Path = tmp_path_factory.mktemp("web-cluster")
    c = Cluster(log_dir, coordinators=1, workers=WORKERS, threads=1)
    try:
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture
def page(browser, request):
    """A fresh page; console errors and page errors are printed when a test fails."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    p = context.new_page()
    p.set_default_timeout(30_000)
    messages = []
    p.on("console", lambda m: messages.append(f"console.{m.type}: {m.text}"))
    p.on("pageerror", lambda e: messages.append(f"pageerror: {e}"))
    yield p
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print("\n".join(messages[-50:]))
    context.close()
