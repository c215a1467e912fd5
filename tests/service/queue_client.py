"""A small gRPC client that acts as a worker, for testing the queue without the renderer:
real gRPC to a real coordinator; its "rendering" is a constant value per task.
It speaks the queue protocol as the C++ worker does: a worker token in the
`authorization` metadata, batched leases, heartbeats of every lease held, and
sums as little-endian bytes."""
import grpc
import numpy as np
import queue_pb2
import queue_pb2_grpc
import scene_pb2
from snell_service.queue.estimate import replica_counts


class QueueClient:
    def __init__(self, address: str, worker_id: str, threads: int = 1, token: str | None = None,
                 credentials: grpc.ChannelCredentials | None = None, memory_budget_bytes: int = 0,
                 options: list | None = None):
        opts = [("grpc.max_receive_message_length", 64 << 20), ("grpc.max_send_message_length", 64 << 20)]
        opts += options or []
        self.channel = (grpc.secure_channel(address, credentials, options=opts) if credentials
                        else grpc.insecure_channel(address, options=opts))
        self.stub = queue_pb2_grpc.TileQueueStub(self.channel)
        self.metadata = [("authorization", f"Bearer {token}")] if token else []
        self.me = queue_pb2.WorkerInfo(worker_id=worker_id, host="test", threads=threads, version="test",
                                       memory_budget_bytes=memory_budget_bytes, rss_bytes=1 << 20)

    def close(self) -> None:
        self.channel.close()

    def lease_many(self, max_tasks: int = 1, wait_ms: int = 300, photon_maps: list[tuple] = ()) -> list:
        maps = [queue_pb2.PassRef(job_id=j, render_name=r, **{"pass": p}) for j, r, p in photon_maps]
        reply = self.stub.Lease(queue_pb2.LeaseRequest(worker=self.me, wait_ms=wait_ms, max_tasks=max_tasks,
                                                       photon_maps=maps),
                                timeout=wait_ms / 1000 + 10, metadata=self.metadata)
        return list(reply.tasks)

    def lease(self, wait_ms: int = 300):
        tasks = self.lease_many(1, wait_ms)
        return tasks[0] if tasks else None

    def heartbeat_all(self, tasks: list, attempts: list[int] | None = None) -> list:
        refs = [queue_pb2.LeaseRef(lease_id=t.lease_id, attempt=a)
                for t, a in zip(tasks, attempts or [t.attempt for t in tasks])]
        reply = self.stub.Heartbeat(queue_pb2.HeartbeatRequest(worker=self.me, leases=refs), timeout=10,
                                    metadata=self.metadata)
        return list(reply.leases)

    def heartbeat(self, task, attempt: int | None = None):
        return self.heartbeat_all([task], None if attempt is None else [attempt])[0]

    def result(self, task, value: float = 0.5, attempt: int | None = None, pixels: int | None = None):
        """The sums of `count` samples of `value` in every channel of every pixel."""
        pixels = task.tile.width * task.tile.height if pixels is None else pixels
        n = task.count
        return queue_pb2.TileResult(
            lease_id=task.lease_id, job_id=task.job_id, render_name=task.render_name, tile=task.tile,
            first=task.first, count=n, attempt=task.attempt if attempt is None else attempt,
            sum=np.full(3 * pixels, value * n, "<f8").tobytes(),
            sum_sq=np.full(3 * pixels, value * value * n, "<f8").tobytes(),
            samples=np.full(pixels, n, "<u4").tobytes(),
            replica_sum=np.tile(3 * value * replica_counts(task.first, n), pixels).astype("<f8").tobytes(),
            stats=scene_pb2.RenderStats(seconds=0.001), worker_id=self.me.worker_id, **{"pass": getattr(task, "pass")})

    def report(self, task, value: float = 0.5, attempt: int | None = None, result=None):
        return self.stub.Report(result or self.result(task, value, attempt), timeout=30, metadata=self.metadata)

    def report_many(self, results: list) -> list:
        reply = self.stub.ReportMany(queue_pb2.ReportBatch(results=results), timeout=30, metadata=self.metadata)
        return list(reply.replies)

    def release(self, task) -> None:
        self.stub.Release(queue_pb2.ReleaseRequest(lease_id=task.lease_id, attempt=task.attempt, worker=self.me),
                          timeout=10, metadata=self.metadata)

    def fail(self, task, field: str, message: str, transient: bool = False) -> None:
        self.stub.Fail(queue_pb2.FailRequest(lease_id=task.lease_id, attempt=task.attempt, job_id=task.job_id,
                                             field=field, message=message, transient=transient, worker=self.me),
                       timeout=10, metadata=self.metadata)

    def get_scene(self, task, scene_id: str | None = None, lease_id: str | None = None):
        return self.stub.GetScene(queue_pb2.GetSceneRequest(scene_id=scene_id or task.scene_id,
                                                            lease_id=task.lease_id if lease_id is None else lease_id),
                                  timeout=10, metadata=self.metadata)

    def get_blob(self, task, sha256: str) -> bytes:
        chunks = self.stub.GetBlob(queue_pb2.GetBlobRequest(sha256=sha256, lease_id=task.lease_id), timeout=30,
                                   metadata=self.metadata)
        return b"".join(c.data for c in chunks)

    def drain(self, value: float = 0.5, wait_ms: int = 300, max_tasks: int = 1) -> list:
        """Lease and report until nothing is left; returns the tasks in lease order."""
        done = []
        while tasks := self.lease_many(max_tasks, wait_ms):
            for task in tasks:
                assert self.report(task, value).accepted
                done.append(task)
        return done


def code_of(call) -> grpc.StatusCode:
    """The status code a call ends with (OK when it returns)."""
    try:
        call()
    except grpc.RpcError as e:
        return e.code()
    return grpc.StatusCode.OK
