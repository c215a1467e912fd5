"""Shared fixtures: the generated proto modules on the path, a real cluster per test,
and the `needs_built` marker for tests that run binaries of the build."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cluster import GEN_PYTHON, Cluster, cli_render, scene_at  # noqa: E402

sys.path.insert(0, str(GEN_PYTHON))


@pytest.fixture
def log_dir(tmp_path: Path) -> Path:
    """Where the processes of one test write their logs (shown when the test fails)."""
    return tmp_path


REFERENCE_SEED = 4321  # no test renders with it, so a reference's noise is independent of theirs
# A reference's samples per pixel. Its own relMSE is estimated and subtracted by the
# tests that measure against it, so it need only be well below their targets: at 2048
# spp it is 1.5-12% of the budget tests' target^2 (theirs end at 31-255 spp), and the
# uncertainty of that subtraction is a few percent of it (4096 spp cost 40 s more of CI).
REFERENCE_SPP = 2048


@pytest.fixture(scope="session")
def pt_reference(tmp_path_factory):
    """pt_reference(name, size): a converged path-traced EXR (REFERENCE_SPP spp) of an
    example scene at size x size, rendered once a session. The CLI's and the service's
    budget tests measure against the same ones (each of them rendering its own took 74 s
    of CI)."""
    out = tmp_path_factory.mktemp("references")
    made = {}

    def get(name: str, size: int) -> dict:
        if (name, size) not in made:
            _, path = scene_at(name, out, size, size)
            made[name, size] = cli_render(path, out / f"{name}-{size}.exr", "pt", REFERENCE_SPP, seed=REFERENCE_SEED)
        return made[name, size]
    return get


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


# `make test` builds every binary before it runs pytest and sets this, so there
# a missing binary is a broken build, not a reason to skip: the test errors.
# A standalone pytest run (no variable) skips such tests, saying what is missing.
REQUIRE_BUILT = os.environ.get("SNELL_REQUIRE_BUILT") == "1"


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "needs_built(*paths): the test runs these binaries of the build; a missing one fails it under "
        "make test (SNELL_REQUIRE_BUILT=1) and skips it otherwise")


def missing_binaries(item) -> list[str]:
    return [str(p) for mark in item.iter_markers("needs_built") for p in mark.args if not Path(p).exists()]


def pytest_runtest_setup(item):
    missing = missing_binaries(item)
    if not missing:
        return
    what = f"not built: {', '.join(missing)}"
    if REQUIRE_BUILT:
        pytest.fail(f"{what}; make test builds every binary before the tests, so the build is broken",
                    pytrace=False)
    pytest.skip(f"{what} (make build)")
