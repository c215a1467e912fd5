"""The TileQueue gRPC service that workers call: thin, the logic is in queue/."""
import grpc
from redis.asyncio import Redis

from .core.config import Settings
from .proto import queue_pb2, queue_pb2_grpc, scene_pb2
from .queue import commit, control, keys, lease
from .queue.records import Render

BLOB_CHUNK = 1 << 20
MAX_MESSAGE = 512 << 20  # inline meshes and big tiles exceed gRPC's 4 MB default


class TileQueue(queue_pb2_grpc.TileQueueServicer):
    def __init__(self, redis: Redis, settings: Settings):
        self.r, self.s = redis, settings

    async def Lease(self, request, context):
        task = await lease.lease(self.r, self.s, request.worker, request.wait_ms)
        return queue_pb2.LeaseReply(task=task) if task is not None else queue_pb2.LeaseReply()

    async def GetScene(self, request, context):
        data = await self.r.get(keys.scene(request.scene_id))
        if data is None:
            await context.abort(grpc.StatusCode.NOT_FOUND, f"no scene {request.scene_id}")
        scene = scene_pb2.Scene.FromString(data)
        blobs = sorted({s.mesh.blob for s in scene.shapes if s.HasField("mesh") and s.mesh.blob})
        return queue_pb2.GetSceneReply(scene=scene, blobs=blobs)

    async def GetBlob(self, request, context):
        key = keys.blob(request.sha256)
        total = await self.r.strlen(key)
        if not total:
            await context.abort(grpc.StatusCode.NOT_FOUND, f"no blob {request.sha256}")
        for start in range(0, total, BLOB_CHUNK):
            data = await self.r.getrange(key, start, start + BLOB_CHUNK - 1)
            yield queue_pb2.BlobChunk(data=data, total_size=total)

    async def Heartbeat(self, request, context):
        ok, reason = await control.heartbeat(self.r, self.s, request.lease_id, request.attempt, request.worker)
        return queue_pb2.HeartbeatReply(keep_going=ok, reason=reason)

    async def Report(self, request, context):
        accepted, reason = await commit.report(self.r, self.s, request)
        return queue_pb2.ReportReply(accepted=accepted, reason=reason)

    async def Release(self, request, context):
        await control.hand_back(self.r, self.s, request.lease_id, request.attempt, request.worker, costs_try=False)
        return queue_pb2.ReleaseReply()

    async def Fail(self, request, context):
        if request.transient:
            await control.hand_back(self.r, self.s, request.lease_id, request.attempt, request.worker, costs_try=True)
            return queue_pb2.FailReply()
        job_id, render_name = (request.lease_id.split("/") + ["", ""])[:2]
        render = Render.from_redis(await self.r.hgetall(keys.render(job_id, render_name)))
        field = control.worker_error_path(request.field, render if render.name else None)
        await control.fail_job(self.r, self.s, job_id, field, request.message)
        return queue_pb2.FailReply()


def create_server(redis: Redis, settings: Settings) -> grpc.aio.Server:
    server = grpc.aio.server(options=[("grpc.max_receive_message_length", MAX_MESSAGE),
                                      ("grpc.max_send_message_length", MAX_MESSAGE)])
    queue_pb2_grpc.add_TileQueueServicer_to_server(TileQueue(redis, settings), server)
    server.add_insecure_port(f"{settings.grpc_host}:{settings.grpc_port}")
    return server
