"""gRPC over TLS, and mutual TLS, end to end: certificates from a CA made at test
time (trustme), a real coordinator, real gRPC, a stand-in worker."""
import grpc
import pytest
import trustme
from queue_client import QueueClient, code_of

SCENE = {"camera": {"width": 32, "height": 32}, "shapes": [{"sphere": {"radius": 1}}]}
JOB = {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": 3}], "tile_size": 16}


def write_pem(directory, name: str, blobs) -> str:
    path = directory / name
    path.write_bytes(b"".join(b.bytes() for b in blobs))
    return str(path)


@pytest.fixture
def pki(tmp_path):
    ca, stranger = trustme.CA(), trustme.CA()
    server = ca.issue_cert("127.0.0.1")
    return {"ca": ca, "stranger": stranger, "dir": tmp_path,
            "cert": write_pem(tmp_path, "server.pem", server.cert_chain_pems),
            "key": write_pem(tmp_path, "server.key", [server.private_key_pem]),
            "ca_file": write_pem(tmp_path, "ca.pem", [ca.cert_pem])}


def client_credentials(pki, ca=None, common_name: str | None = None) -> grpc.ChannelCredentials:
    if common_name is None:
        return grpc.ssl_channel_credentials(root_certificates=pki["ca"].cert_pem.bytes())
    cert = (ca or pki["ca"]).issue_cert(f"{common_name}.workers.test", common_name=common_name)
    return grpc.ssl_channel_credentials(root_certificates=pki["ca"].cert_pem.bytes(),
                                        private_key=cert.private_key_pem.bytes(),
                                        certificate_chain=b"".join(b.bytes() for b in cert.cert_chain_pems))


def test_tls_serves_a_verified_client_and_refuses_plaintext(make_cluster, pki):
    cluster = make_cluster(tls_cert_file=pki["cert"], tls_key_file=pki["key"], http_ca=pki["ca_file"])
    job = cluster.submit(JOB).json()
    token = cluster.tokens["worker"]
    plain = QueueClient(cluster.coordinator.grpc_address, "tls-plain", token=token)
    assert code_of(lambda: plain.lease(50)) == grpc.StatusCode.UNAVAILABLE
    secure = QueueClient(cluster.coordinator.grpc_address, "tls-a", token=token,
                         credentials=client_credentials(pki))
    assert len(secure.drain()) == 4 * 2  # 4 tiles, passes of 1 and 2 spp
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    untrusting = QueueClient(cluster.coordinator.grpc_address, "tls-b", token=token,
                             credentials=grpc.ssl_channel_credentials(pki["stranger"].cert_pem.bytes()))
    assert code_of(lambda: untrusting.lease(50)) == grpc.StatusCode.UNAVAILABLE  # the server's cert is not its CA's
    for c in (plain, secure, untrusting):
        c.close()


def test_mtls_demands_a_client_certificate_of_its_ca_and_binds_leases_to_it(make_cluster, pki):
    cluster = make_cluster(tls_cert_file=pki["cert"], tls_key_file=pki["key"], http_ca=pki["ca_file"],
                           grpc_client_ca_file=pki["ca_file"])
    job = cluster.submit(JOB).json()
    token, address = cluster.tokens["worker"], cluster.coordinator.grpc_address
    no_cert = QueueClient(address, "m-a", token=token, credentials=client_credentials(pki))
    assert code_of(lambda: no_cert.lease(50)) == grpc.StatusCode.UNAVAILABLE  # the handshake fails
    foreign = QueueClient(address, "m-a", token=token,
                          credentials=client_credentials(pki, pki["stranger"], "worker-x"))
    assert code_of(lambda: foreign.lease(50)) == grpc.StatusCode.UNAVAILABLE
    a = QueueClient(address, "m-a", token=token, credentials=client_credentials(pki, common_name="worker-a"))
    no_token = QueueClient(address, "m-a", credentials=client_credentials(pki, common_name="worker-a"))
    assert code_of(lambda: no_token.lease(50)) == grpc.StatusCode.UNAUTHENTICATED  # a certificate is not a token
    task = a.lease()
    # same token and worker id, another machine's certificate: not the holder
    b = QueueClient(address, "m-a", token=token, credentials=client_credentials(pki, common_name="worker-b"))
    assert code_of(lambda: b.report(task)) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: b.get_scene(task)) == grpc.StatusCode.PERMISSION_DENIED
    assert a.get_scene(task).scene.camera.width == 32
    assert a.report(task).accepted
    a.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    for c in (no_cert, foreign, a, no_token, b):
        c.close()
