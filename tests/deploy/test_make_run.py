"""`make run`, the README's first command, as a user meets it (deploy/run.sh,
which `make run` calls after `make build`): Redis with its append-only file, a
coordinator and the workers come up on loopback, the example job it submits
renders with both integrators, and Ctrl-C stops every process the script
started. Its state goes to a temporary SNELL_STATE_DIR, not the user's .snell/."""
import os
import re
import signal
import subprocess
import time

import httpx
import pytest
from cluster import REPO, WORKER_BIN, free_port, wait_until

pytestmark = pytest.mark.needs_built(WORKER_BIN)


def group_pids(pgid: int) -> set[int]:
    """The processes of a process group (the script and everything it started)."""
    out = subprocess.run(["ps", "-o", "pid=", "-g", str(pgid)], capture_output=True, text=True).stdout
    return {int(p) for p in out.split()}


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_make_run_renders_the_example_and_ctrl_c_stops_all_it_started(tmp_path):
    env = {**os.environ, "SNELL_STATE_DIR": str(tmp_path / "state"), "SNELL_HTTP_PORT": str(free_port()),
           "SNELL_GRPC_PORT": str(free_port())}
    env.pop("REDIS_URL", None)
    log = tmp_path / "run.log"
    with open(log, "w") as out:
        # SIGINT as a terminal leaves it: a shell that starts with it ignored cannot trap it,
        # and a suite run in the background (`make test &`) hands the ignore down.
        script = subprocess.Popen([str(REPO / "deploy" / "run.sh")], cwd=REPO, env=env, stdout=out,
                                  stderr=subprocess.STDOUT, start_new_session=True,
                                  preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    started: set[int] = set()
    try:
        viewer = wait_until(lambda: re.search(r"^run: viewer (http://\S+)/#token=(\S+)$", log.read_text(), re.M),
                            120, "make run to print the viewer URL")
        url, token = viewer.groups()
        started = group_pids(script.pid) - {script.pid}
        headers = {"authorization": f"Bearer {token}"}
        jobs = httpx.get(f"{url}/api/v1/jobs", headers=headers, timeout=10).json()["jobs"]
        assert len(jobs) >= 1, jobs
        job_id = re.search(r"^job ([0-9a-f]+):", log.read_text(), re.M).group(1)
        assert job_id in {j["id"] for j in jobs}

        def rendering() -> bool:
            renders = httpx.get(f"{url}/api/v1/jobs/{job_id}", headers=headers, timeout=10).json()["renders"]
            return {r["name"] for r in renders if r["passes_done"] * r["tiles_per_pass"] + r["tiles_done_current_pass"]
                    } == {"pt", "pm"}
        wait_until(rendering, 120, "both renders of the example to have tiles")
        workers = httpx.get(f"{url}/api/v1/workers", headers=headers, timeout=10).json()["workers"]
        assert len(workers) == os.cpu_count(), workers  # one worker per core
        assert any((tmp_path / "state" / "redis").iterdir()), "Redis keeps no append-only file"
        assert len(started) >= 2 + len(workers), started  # redis, the coordinator, the workers (and their helpers)

        script.send_signal(signal.SIGINT)  # Ctrl-C
        script.wait(60)
        wait_until(lambda: not any(alive(p) for p in started), 30, "every process make run started to stop")
        assert "run: stopping" in log.read_text()
    finally:
        for pid in [script.pid, *started]:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
