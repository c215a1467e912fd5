"""Schemathesis against the coordinator's OpenAPI document, on a real coordinator and
redis-server, as an admin (who may call every route): no response may be a 5xx or
disagree with the document (status code, content type, headers, body schema).

`make test` runs a bounded, seeded pass; `make fuzz` a long random one
(SNELL_HTTP_FUZZ_S seconds). Two checks are left out because the API means
otherwise: `use_after_free` (cancelling a job keeps it readable, it is not a
delete) and `positive_data_acceptance` (a scene's rules are more than JSON
Schema can say, so schema-valid scenes may be refused with a 422 naming the field)."""
import os
import subprocess

from cluster import VENV_BIN, child_env

EXCLUDED = "use_after_free,positive_data_acceptance"
FUZZ_S = os.environ.get("SNELL_HTTP_FUZZ_S")


def test_the_api_matches_its_openapi_document(make_cluster, capsys):
    cluster = make_cluster(max_width=256, max_height=256, rate_limit_rps=0)
    argv = [str(VENV_BIN / "schemathesis"), "run", f"{cluster.url}/openapi.json",
            "-H", f"Authorization: Bearer {cluster.tokens['admin']}", "--checks", "all",
            "--exclude-checks", EXCLUDED, "--workers", "1", "--request-timeout", "30"]
    if FUZZ_S:
        argv += ["--max-time", FUZZ_S]
    else:
        argv += ["--max-examples", "3", "--seed", "1", "--generation-deterministic"]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=1800 + int(FUZZ_S or 0),
                         env=child_env(), cwd=cluster.log_dir)
    counts = [line.strip() for line in run.stdout.splitlines() if " generated" in line]
    with capsys.disabled():
        print(f"\n  schemathesis: {counts[-1] if counts else run.stdout[-300:]}")
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
