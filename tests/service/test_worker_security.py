"""The real worker against a coordinator that authenticates: TLS with the
coordinator verified against a CA (--tls-ca), mutual TLS with a client
certificate (--tls-cert, --tls-key), and a wrong worker token that the worker
logs and backs off from, never crashing, until an operator fixes its token
file. Certificates come from a CA made at test time (trustme)."""
import json

import pytest
from cluster import SCENES, WORKER_BIN, wait_until
from test_grpc_tls import pki, write_pem  # noqa: F401 (a fixture)

pytestmark = pytest.mark.skipif(not WORKER_BIN.exists(), reason="snell-worker is not built (make build)")


def body() -> dict:
    scene = json.loads((SCENES / "cornell.json").read_text())
    scene["camera"].update(width=16, height=16)
    return {"scene": scene, "renders": [{"name": "pt", "integrator": "pt", "spp": 2}], "tile_size": 16}


def submit(cluster) -> str:
    r = cluster.submit(body())
    assert r.status_code == 201, r.text
    return r.json()["id"]


def client_cert(pki, name: str, ca=None) -> list[str]:
    cert = (ca or pki["ca"]).issue_cert(f"{name}.workers.test", common_name=name)
    return ["--tls-cert", write_pem(pki["dir"], f"{name}.pem", cert.cert_chain_pems),
            "--tls-key", write_pem(pki["dir"], f"{name}.key", [cert.private_key_pem])]


def stuck(worker, what: str) -> bool:
    """The worker says `what`, is alive, and has rendered nothing."""
    log = worker.proc.log_text()
    return what in log and worker.proc.alive() and "built scene" not in log


def test_a_worker_renders_over_tls_and_one_that_cannot_verify_gets_nowhere(make_cluster, pki):
    cluster = make_cluster(tls_cert_file=pki["cert"], tls_key_file=pki["key"])
    plaintext = cluster.add_worker()
    stranger = write_pem(pki["dir"], "stranger.pem", [pki["stranger"].cert_pem])
    untrusting = cluster.add_worker(extra=["--tls-ca", stranger])
    job = submit(cluster)
    for w in (plaintext, untrusting):
        wait_until(lambda: stuck(w, "unreachable"), 30, f"{w.name} to fail to connect")
    verified = cluster.add_worker(extra=["--tls-ca", pki["ca_file"]])
    assert cluster.wait_job(job, 60)["status"] == "done"
    assert "built scene" in verified.proc.log_text()
    assert stuck(plaintext, "unreachable") and stuck(untrusting, "unreachable")


def test_mtls_takes_a_worker_with_a_client_certificate_of_its_ca(make_cluster, pki):
    cluster = make_cluster(tls_cert_file=pki["cert"], tls_key_file=pki["key"], grpc_client_ca_file=pki["ca_file"])
    no_cert = cluster.add_worker(extra=["--tls-ca", pki["ca_file"]])
    foreign = cluster.add_worker(extra=["--tls-ca", pki["ca_file"], *client_cert(pki, "foreign", pki["stranger"])])
    job = submit(cluster)
    for w in (no_cert, foreign):
        wait_until(lambda: stuck(w, "unreachable"), 30, f"{w.name} to be refused in the handshake")
    good = cluster.add_worker(extra=["--tls-ca", pki["ca_file"], *client_cert(pki, "worker-a")])
    assert cluster.wait_job(job, 60)["status"] == "done"
    assert "built scene" in good.proc.log_text()


def test_a_refused_token_is_logged_retried_and_picked_up_once_fixed(make_cluster, tmp_path):
    cluster = make_cluster()
    token_file = tmp_path / "rotating.token"
    token_file.write_text("not-a-worker-token\n")
    worker = cluster.add_worker(token_file=token_file)
    alice = tmp_path / "alice.token"  # a user's token is not a worker's
    alice.write_text(cluster.tokens["alice"] + "\n")
    user = cluster.add_worker(token_file=alice)
    job = submit(cluster)
    for w in (worker, user):
        wait_until(lambda: stuck(w, "refused the worker's credentials"), 30, f"{w.name} to be refused")
    token_file.write_text(cluster.tokens["worker"] + "\n")  # the operator rotates the token
    assert cluster.wait_job(job, 60)["status"] == "done"
    log = worker.proc.log_text()
    assert "read a new worker token" in log and "accepts the worker's credentials again" in log
    assert log.count("refused the worker's credentials") == 1  # said once, not per retry
    assert stuck(user, "refused the worker's credentials")
