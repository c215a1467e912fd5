"""TLS and credentials on the coordinator's two network sides, with certificates made
at test time (trustme): HTTPS from tls_cert_file/tls_key_file, and Redis through an
ACL user with a password, over plain TCP and over TLS (rediss://). Each runs a job
to the end with a real worker, so the gRPC side's Redis clients are covered too."""
import ssl

import httpx
import pytest
import trustme

from cluster import wait_until

JOB = {"scene": {"camera": {"width": 16, "height": 16},
                 "shapes": [{"sphere": {"radius": 1}, "emission": {"radiance": [1, 1, 1]}}]},
       "renders": [{"name": "pt", "integrator": "pt", "spp": 2}], "tile_size": 16}


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """A throwaway CA and a certificate for 127.0.0.1 and localhost, as PEM files."""
    d = tmp_path_factory.mktemp("pki")
    ca = trustme.CA()
    cert = ca.issue_cert("127.0.0.1", "localhost")
    paths = {"ca": d / "ca.pem", "cert": d / "cert.pem", "key": d / "key.pem"}
    ca.cert_pem.write_to_path(str(paths["ca"]))
    cert.private_key_pem.write_to_path(str(paths["key"]))
    for i, blob in enumerate(cert.cert_chain_pems):
        blob.write_to_path(str(paths["cert"]), append=i > 0)
    return paths


def run_job(cluster, verify=True) -> dict:
    r = httpx.post(f"{cluster.url}/api/v1/jobs", json=JOB, headers=cluster.headers(), verify=verify, timeout=30)
    assert r.status_code == 201, r.text

    def done():
        j = httpx.get(f"{cluster.url}/api/v1/jobs/{r.json()['id']}", headers=cluster.headers(), verify=verify).json()
        return j if j["status"] in ("done", "failed", "cancelled") else None
    return wait_until(done, 60, "the job to end", interval=0.1)


def test_https_with_a_test_ca_and_plaintext_refused(make_cluster, pki):
    cluster = make_cluster(tls_cert_file=pki["cert"], tls_key_file=pki["key"], http_ca=pki["ca"])
    cluster.add_worker(extra=["--tls-ca", str(pki["ca"])])  # the coordinator's gRPC port speaks TLS too
    assert cluster.url.startswith("https://")
    assert run_job(cluster, verify=ssl.create_default_context(cafile=str(pki["ca"])))["status"] == "done"
    with pytest.raises(httpx.ConnectError):  # a client that does not trust the CA
        httpx.get(f"{cluster.url}/healthz", timeout=5)
    with pytest.raises(httpx.HTTPError):  # plaintext HTTP to the TLS port gets no answer
        httpx.get(cluster.url.replace("https://", "http://") + "/healthz", timeout=5)


def test_redis_with_an_acl_user_and_password(make_cluster):
    cluster = make_cluster(workers=1, redis={"user": "snell", "password": "s3cret-for-tests"})
    assert "snell:s3cret-for-tests@" in cluster.redis.url
    assert run_job(cluster)["status"] == "done"
    import redis
    with pytest.raises(redis.exceptions.RedisError, match="(?i)auth"):  # the default user is off
        redis.Redis(port=cluster.redis.port).ping()


def test_redis_over_tls(make_cluster, pki):
    tls = (pki["cert"], pki["key"], pki["ca"])
    cluster = make_cluster(workers=1, redis={"tls": tls, "user": "snell", "password": "pw"},
                           redis_tls_ca_file=pki["ca"])
    assert cluster.redis.url.startswith("rediss://")
    assert run_job(cluster)["status"] == "done"
    health = httpx.get(f"{cluster.url}/healthz").json()
    assert (health["status"], health["redis"]) == ("ok", "ok"), health
