"""A small gRPC client that acts as a worker, for testing the queue without the renderer:
real gRPC to a real coordinator; its "rendering" is a constant value per task."""
import grpc
import queue_pb2
import scene_pb2
import queue_pb2_grpc


class QueueClient:
    def __init__(self, address: str, worker_id: str, threads: int = 1):
        self.channel = grpc.insecure_channel(address)
        self.stub = queue_pb2_grpc.TileQueueStub(self.channel)
        self.me = queue_pb2.WorkerInfo(worker_id=worker_id, host="test", threads=threads, version="test")

    def close(self) -> None:
        self.channel.close()

    def lease(self, wait_ms: int = 300):
        reply = self.stub.Lease(queue_pb2.LeaseRequest(worker=self.me, wait_ms=wait_ms), timeout=wait_ms / 1000 + 10)
        return reply.task if reply.HasField("task") else None

    def heartbeat(self, task):
        return self.stub.Heartbeat(queue_pb2.HeartbeatRequest(lease_id=task.lease_id, attempt=task.attempt,
                                                              worker=self.me), timeout=10)

    def result(self, task, value: float = 0.5, attempt: int | None = None):
        """The sums of `count` samples of `value` in every channel of every pixel."""
        pixels = task.tile.width * task.tile.height
        n = task.count
        return queue_pb2.TileResult(
            lease_id=task.lease_id, job_id=task.job_id, render_name=task.render_name, tile=task.tile,
            first=task.first, count=n, attempt=task.attempt if attempt is None else attempt,
            sum=[value * n] * (3 * pixels), sum_sq=[value * value * n] * (3 * pixels), samples=[n] * pixels,
            stats=scene_pb2.RenderStats(seconds=0.001), worker_id=self.me.worker_id, **{"pass": getattr(task, "pass")})

    def report(self, task, value: float = 0.5, attempt: int | None = None):
        return self.stub.Report(self.result(task, value, attempt), timeout=30)

    def release(self, task) -> None:
        self.stub.Release(queue_pb2.ReleaseRequest(lease_id=task.lease_id, attempt=task.attempt, worker=self.me),
                          timeout=10)

    def fail(self, task, field: str, message: str, transient: bool = False) -> None:
        self.stub.Fail(queue_pb2.FailRequest(lease_id=task.lease_id, attempt=task.attempt, job_id=task.job_id,
                                             field=field, message=message, transient=transient, worker=self.me),
                       timeout=10)

    def drain(self, value: float = 0.5, wait_ms: int = 300) -> list:
        """Lease and report until nothing is left; returns the tasks in lease order."""
        done = []
        while (task := self.lease(wait_ms)) is not None:
            assert self.report(task, value).accepted
            done.append(task)
        return done
