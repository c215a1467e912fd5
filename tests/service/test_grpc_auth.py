"""Who may call the TileQueue, and what a caller may do with a lease: real
redis-server, a real coordinator, real gRPC; stand-in workers (queue_client.py).

Every RPC needs a worker token (else UNAUTHENTICATED); a lease is good only for
the worker it was given to, at its current attempt (else PERMISSION_DENIED, or
a dropped result for an attempt that was the caller's and was reclaimed);
GetScene and GetBlob serve only what a task the caller holds needs."""
import grpc
import numpy as np
import pytest
import queue_pb2
from queue_client import QueueClient, code_of

from snell_service.core.auth import Role
from snell_service.queue import keys
from snell_service.tokens import add_token

LEASE_TIMEOUT_S = 1.0
SCENE = {"camera": {"width": 64, "height": 64}, "shapes": [{"sphere": {"radius": 1}}]}
OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def body(spp: int = 7, scene=None) -> dict:
    return {"scene": scene or SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}], "tile_size": 32}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    from cluster import Cluster
    c = Cluster(tmp_path_factory.mktemp("grpc-auth"), coordinators=0)
    try:
        c.tokens["worker2"] = add_token(c.tokens_file, "worker2", Role.WORKER)  # a second worker principal
        c.add_coordinator(lease_timeout_s=LEASE_TIMEOUT_S, heartbeat_ms=200, max_tries=3)
        yield c
    finally:
        c.stop()


def worker(cluster, name: str, who: str = "worker", **kw) -> QueueClient:
    return QueueClient(cluster.coordinator.grpc_address, name, token=cluster.tokens.get(who, who), **kw)


def submit(cluster, b=None, files=None) -> dict:
    r = cluster.submit(b or body(), files)
    assert r.status_code == 201, r.text
    return r.json()


def forged(task, secret: str = "0" * 32) -> str:
    return keys.lease_id(keys.parse_lease_id(task.lease_id)[0].id, secret)


def calls(client: QueueClient, task) -> dict:
    """One call of every RPC, quoting `task` where a lease is needed."""
    return {
        "Lease": lambda: client.lease(wait_ms=50),
        "GetScene": lambda: client.get_scene(task),
        "GetBlob": lambda: client.get_blob(task, "0" * 64),
        "Heartbeat": lambda: client.heartbeat(task),
        "Report": lambda: client.report(task),
        "ReportMany": lambda: client.report_many([client.result(task)]),
        "Release": lambda: client.release(task),
        "Fail": lambda: client.fail(task, "", "nope", transient=True),
    }


RPCS = ("Lease", "GetScene", "GetBlob", "Heartbeat", "Report", "ReportMany", "Release", "Fail")


@pytest.mark.parametrize("who", ["none", "wrong", "alice", "admin"])
def test_every_rpc_refuses_a_caller_without_a_worker_token(cluster, who):
    """No token, a token nobody issued, a user's token and an admin's: UNAUTHENTICATED, nothing done."""
    submit(cluster)
    owner = worker(cluster, "auth-owner")
    task = owner.lease()
    token = {"none": None, "wrong": "snell_" + "x" * 43, "alice": cluster.tokens["alice"],
             "admin": cluster.tokens["admin"]}[who]
    intruder = QueueClient(cluster.coordinator.grpc_address, "auth-owner", token=token)  # even with its worker id
    codes = {name: code_of(call) for name, call in calls(intruder, task).items()}
    assert codes == {name: grpc.StatusCode.UNAUTHENTICATED for name in RPCS}
    assert owner.heartbeat(task).keep_going and owner.report(task).accepted  # the lease was untouched
    owner.drain()
    intruder.close()
    owner.close()


def test_the_worker_token_is_served_on_every_rpc(cluster):
    job = submit(cluster, body(scene={**SCENE, "shapes": [{"mesh": {"file": "t.obj"}}]}), files={"t.obj": OBJ})
    w = worker(cluster, "auth-ok")
    task = w.lease()
    assert task.job_id == job["id"] and len(task.lease_id.rsplit(".", 1)[1]) == 32
    scene = w.get_scene(task)
    assert len(scene.blobs) == 1 and w.get_blob(task, scene.blobs[0]) == OBJ
    assert w.heartbeat(task).keep_going
    w.release(task)
    again = w.lease(wait_ms=500)
    w.fail(again, "", "out of memory", transient=True)
    last = w.lease(wait_ms=500)
    assert w.report(last).accepted
    w.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    w.close()


def test_a_forged_lease_id_is_refused_everywhere(cluster):
    """The task id is guessable; the secret is not: a guessed lease id commits nothing."""
    job = submit(cluster)
    owner, attacker = worker(cluster, "forge-owner"), worker(cluster, "forge-attacker")
    task = owner.lease()
    fake = queue_pb2.TileTask()
    fake.CopyFrom(task)
    fake.lease_id = forged(task)
    assert code_of(lambda: attacker.report(fake, 1000.0)) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: attacker.release(fake)) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: attacker.fail(fake, "", "poisoned")) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: attacker.get_scene(fake)) == grpc.StatusCode.PERMISSION_DENIED
    state = attacker.heartbeat(fake)
    assert not state.keep_going and state.reason.startswith("lease lost")
    fake.lease_id = "not a lease id"
    assert code_of(lambda: attacker.report(fake)) == grpc.StatusCode.PERMISSION_DENIED
    assert owner.report(task).accepted
    owner.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.5} and set(image["samples"].ravel()) == {7.0}  # nothing forged merged
    assert cluster.metrics()["snell_requests_denied_total"] >= 5
    owner.close()
    attacker.close()


def test_report_many_answers_for_each_result_alone(cluster):
    """One call with a good result, a forged one and a malformed one: each gets what
    Report would have answered it, and only the good one is merged. Sent again (a
    retry after a lost answer), the good one is found committed, not merged twice."""
    job = submit(cluster)
    owner = worker(cluster, "batch-owner")
    held = []
    while len(held) < 3:
        held += owner.lease_many(3 - len(held), wait_ms=500)
    good, bad, short = held
    fake = queue_pb2.TileTask()
    fake.CopyFrom(bad)
    fake.lease_id = forged(bad)
    batch = [owner.result(good), owner.result(fake, 1000.0), owner.result(short, pixels=1)]
    denied_before = cluster.metrics()["snell_requests_denied_total"]
    replies = owner.report_many(batch)
    assert [(r.accepted, r.code) for r in replies] == [
        (True, 0), (False, grpc.StatusCode.PERMISSION_DENIED.value[0]), (False, grpc.StatusCode.INVALID_ARGUMENT.value[0])]
    assert "not held" in replies[1].reason and replies[2].reason.startswith("sum: ")
    assert cluster.metrics()["snell_requests_denied_total"] == denied_before + 1
    again = owner.report_many(batch[:1])
    assert not again[0].accepted and again[0].code == 0 and again[0].reason.startswith("done")
    too_many = [owner.result(bad)] * 17
    assert code_of(lambda: owner.report_many(too_many)) == grpc.StatusCode.INVALID_ARGUMENT
    assert [r.accepted for r in owner.report_many([owner.result(bad), owner.result(short)])] == [True, True]
    owner.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    image = cluster.exr(job["id"], "pt")
    assert set(image["rgb"].ravel()) == {0.5} and set(image["samples"].ravel()) == {7.0}  # each merged once
    owner.close()


def test_a_lease_id_stolen_by_another_worker_is_refused(cluster):
    """The exact lease id, used by another worker (same principal, another worker id; or
    another principal): its Report, Release, Fail and Heartbeat do nothing."""
    job = submit(cluster)
    owner, thief, other_principal = worker(cluster, "steal-owner"), worker(cluster, "steal-thief"), \
        worker(cluster, "steal-owner", who="worker2")
    task = owner.lease()
    for intruder in (thief, other_principal):
        assert code_of(lambda: intruder.report(task, 1000.0)) == grpc.StatusCode.PERMISSION_DENIED
        assert code_of(lambda: intruder.release(task)) == grpc.StatusCode.PERMISSION_DENIED
        assert code_of(lambda: intruder.fail(task, "", "poisoned")) == grpc.StatusCode.PERMISSION_DENIED
        assert not intruder.heartbeat(task).keep_going
    assert code_of(lambda: other_principal.get_scene(task)) == grpc.StatusCode.PERMISSION_DENIED
    assert cluster.job(job["id"])["status"] == "running"
    assert owner.heartbeat(task).keep_going and owner.report(task).accepted
    owner.drain()
    assert set(cluster.exr(job["id"], "pt")["rgb"].ravel()) == {0.5}
    for c in (owner, thief, other_principal):
        c.close()


def test_a_stale_attempt_is_dropped_and_cannot_pose_as_the_current_one(cluster):
    job = submit(cluster)
    first, second = worker(cluster, "stale-a"), worker(cluster, "stale-b")
    old = first.lease()
    import time
    time.sleep(LEASE_TIMEOUT_S + 0.2)
    new = second.lease()
    assert new.attempt == old.attempt + 1
    late = first.report(old, 1000.0)
    assert not late.accepted and late.reason.startswith("stale attempt 1")
    # the old holder quoting the new attempt number with its old lease id
    assert code_of(lambda: first.report(old, 1000.0, attempt=new.attempt)) == grpc.StatusCode.PERMISSION_DENIED
    assert not first.heartbeat(old).keep_going and first.heartbeat(old).reason.startswith("lease lost")
    assert code_of(lambda: first.release(old)) == grpc.StatusCode.OK  # harmless: nothing handed back
    assert second.heartbeat(new).keep_going
    assert second.report(new).accepted
    second.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    assert set(cluster.exr(job["id"], "pt")["rgb"].ravel()) == {0.5}
    first.close()
    second.close()


def test_fail_fails_only_the_callers_own_task(cluster):
    one_task = body(spp=1, scene={**SCENE, "camera": {"width": 32, "height": 32}})
    a, b = worker(cluster, "fail-a"), worker(cluster, "fail-b")
    job = submit(cluster, one_task)
    task = a.lease()
    assert task.job_id == job["id"]
    other_job = submit(cluster, one_task)
    mine = b.lease()
    assert mine.job_id == other_job["id"]
    # FailRequest.job_id is ignored: the job is the lease's
    b.stub.Fail(queue_pb2.FailRequest(lease_id=mine.lease_id, attempt=mine.attempt, job_id=job["id"],
                                      message="mine is bad", worker=b.me), timeout=10, metadata=b.metadata)
    assert cluster.job(mine.job_id)["status"] == "failed"
    assert code_of(lambda: b.fail(task, "", "yours is bad")) == grpc.StatusCode.PERMISSION_DENIED
    assert cluster.job(task.job_id)["status"] == "running"
    a.report(task)
    a.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    a.close()
    b.close()


def test_scenes_and_blobs_are_served_only_for_tasks_the_caller_holds(cluster):
    mesh_job = submit(cluster, body(scene={**SCENE, "shapes": [{"mesh": {"file": "t.obj"}}]}), files={"t.obj": OBJ})
    w = worker(cluster, "scene-a")
    task = w.lease()
    assert task.job_id == mesh_job["id"]
    blob = w.get_scene(task).blobs[0]
    other = submit(cluster, body(spp=3, scene={**SCENE, "camera": {"width": 32, "height": 32}}))
    r = cluster.redis.client()
    other_scene = r.hget(keys.job(other["id"]), "scene_id").decode()
    assert code_of(lambda: w.get_scene(task, scene_id=other_scene)) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: w.get_blob(task, "a" * 64)) == grpc.StatusCode.PERMISSION_DENIED
    assert w.report(task).accepted  # no longer held: nothing more of it is served
    assert code_of(lambda: w.get_scene(task)) == grpc.StatusCode.PERMISSION_DENIED
    assert code_of(lambda: w.get_blob(task, blob)) == grpc.StatusCode.PERMISSION_DENIED
    w.drain()
    w.close()


def test_malformed_and_oversized_requests_are_refused_without_harm(cluster):
    job = submit(cluster)
    w = worker(cluster, "size-a")
    task = w.lease()
    pixels = task.tile.width * task.tile.height
    short = w.result(task, pixels=pixels - 1)
    assert code_of(lambda: w.report(task, result=short)) == grpc.StatusCode.INVALID_ARGUMENT
    nan = w.result(task)
    nan.sum = np.full(3 * pixels, np.nan, "<f8").tobytes()
    assert code_of(lambda: w.report(task, result=nan)) == grpc.StatusCode.INVALID_ARGUMENT
    moved = w.result(task)
    moved.tile.x += 1
    assert code_of(lambda: w.report(task, result=moved)) == grpc.StatusCode.INVALID_ARGUMENT
    huge = w.result(task)
    huge.sum = b"\0" * (5 << 20)  # over the largest legal Report
    assert code_of(lambda: w.report(task, result=huge)) == grpc.StatusCode.RESOURCE_EXHAUSTED
    # A batch is bounded as a whole, by the largest legal Report, and in count.
    halves = [w.result(task), w.result(task)]
    for half in halves:
        half.sum = b"\0" * (3 << 20)  # each under the bound (4.3 MB), the two over it
    assert code_of(lambda: w.report_many(halves)) == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert code_of(lambda: w.report_many([w.result(task)] * 17)) == grpc.StatusCode.INVALID_ARGUMENT
    big = queue_pb2.HeartbeatRequest(worker=w.me, leases=[queue_pb2.LeaseRef(lease_id="x" * 1000, attempt=1)] * 300)
    assert code_of(lambda: w.stub.Heartbeat(big, timeout=10, metadata=w.metadata)) == \
        grpc.StatusCode.RESOURCE_EXHAUSTED
    maps = [("ab", "pm", p) for p in range(300)]
    assert code_of(lambda: w.lease_many(1, 50, photon_maps=maps)) == grpc.StatusCode.INVALID_ARGUMENT
    nobody = QueueClient(cluster.coordinator.grpc_address, "bad id with spaces", token=cluster.tokens["worker"])
    assert code_of(lambda: nobody.lease(50)) == grpc.StatusCode.INVALID_ARGUMENT
    assert w.heartbeat(task).keep_going and w.report(task).accepted  # the lease survived all that
    w.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    w.close()
    nobody.close()


@pytest.mark.parametrize("method", ["Report", "ReportMany", "Lease", "Heartbeat"])
def test_bytes_that_do_not_parse_are_refused_after_the_token_check(cluster, method):
    """The request deserializer (grpc_server.sized) turns bytes that are not the RPC's
    message into INVALID_ARGUMENT naming the RPC, for a caller with a worker token;
    without one the answer is UNAUTHENTICATED, as for any request. The coordinator
    serves on."""
    w = worker(cluster, "garbage")
    raw = w.channel.unary_unary(f"/snell.v1.TileQueue/{method}", request_serializer=None,
                                response_deserializer=None)
    junk = b"\xff\xff\xff\xff\x0f"  # a varint key that never ends
    with pytest.raises(grpc.RpcError) as e:
        raw(junk, timeout=10, metadata=w.metadata)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT and f"{method} request does not parse" in e.value.details()
    with pytest.raises(grpc.RpcError) as e:
        raw(junk, timeout=10)
    assert e.value.code() == grpc.StatusCode.UNAUTHENTICATED
    assert code_of(lambda: w.lease(wait_ms=50)) == grpc.StatusCode.OK  # still serving
    w.close()
