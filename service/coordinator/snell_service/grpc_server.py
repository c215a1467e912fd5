"""The TileQueue gRPC service that workers call: thin, the logic is in queue/.

Every call is authenticated: `authorization: Bearer <token>` metadata with a
worker-role token (core/auth.py), else UNAUTHENTICATED; under mTLS
(grpc_client_ca_file) the TLS handshake also demands a client certificate
signed by that CA, and its common name joins the caller's identity. Leases
are bound to the caller that got them (queue/lease.py: Caller). A coordinator
without any token configured serves anonymous workers, and then refuses to
bind beyond loopback unless `insecure`.

Status codes (proto/queue.proto): PERMISSION_DENIED for a lease the caller
does not hold or a scene/blob of no task it holds, NOT_FOUND for a scene or
blob that is gone, INVALID_ARGUMENT for a malformed request,
RESOURCE_EXHAUSTED for a message over its RPC's limit, UNAVAILABLE while Redis
cannot be reached (the Redis clients reconnect by themselves once it is back).
"""
import asyncio
import functools
import json
import logging
import re

import grpc
from google.protobuf.message import DecodeError
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import ReadOnlyError
from redis.exceptions import TimeoutError as RedisTimeoutError

from .core import redis as redis_clients
from .core.auth import Principal, Role, TokenSource, bearer
from .core.config import Settings, is_loopback
from .proto import queue_pb2
from .queue import commit, control, keys, lease, lua, progress
from .queue.estimate import packed_size
from .queue.records import MAX_TILE_SIZE

log = logging.getLogger("snell.grpc")

BLOB_CHUNK = 1 << 20
# The largest legal Report: a tile of MAX_TILE_SIZE^2 pixels, its sums as bytes, plus ids and stats.
MAX_REPORT = packed_size(MAX_TILE_SIZE * MAX_TILE_SIZE) + (64 << 10)
# Every other request is small; these bound them (checked in the handlers, the server's
# own limit being the Report's).
LIMITS = {"Lease": 64 << 10, "GetScene": 4 << 10, "GetBlob": 4 << 10, "Heartbeat": 256 << 10,
          "Report": MAX_REPORT, "ReportMany": MAX_REPORT, "Release": 16 << 10, "Fail": 64 << 10}
MAX_BATCH_RESULTS = 16  # results in one ReportMany (proto/queue.proto)
MAX_PHOTON_MAPS = 256
WORKER_ID = re.compile(r"^[A-Za-z0-9_.:@-]{1,128}$")
REDIS_DOWN = (RedisConnectionError, RedisTimeoutError, ReadOnlyError)
RECOVER_EVERY_S = 1.0
ANONYMOUS = Principal("anonymous", Role.WORKER)


class Refused(Exception):
    def __init__(self, code: grpc.StatusCode, message: str):
        super().__init__(message)
        self.code, self.message = code, message


class Unfit:
    """In place of a request that is over its RPC's limit (never parsed) or does not parse."""

    def __init__(self, code: grpc.StatusCode, message: str):
        self.refused = Refused(code, message)


def sized(name: str, parse):
    """The request deserializer of an RPC, checking its wire size against LIMITS first
    (rather than the message's ByteSize(), which serializes it again: 10% of the
    coordinator's CPU at tile 64, py-spy)."""
    limit = LIMITS[name]

    def deserialize(data: bytes):
        if len(data) > limit:
            return Unfit(grpc.StatusCode.RESOURCE_EXHAUSTED, f"{name} request over {limit} bytes")
        try:
            return parse(data)
        except DecodeError as e:
            return Unfit(grpc.StatusCode.INVALID_ARGUMENT, f"{name} request does not parse: {e}")
    return deserialize


def rpc(name: str):
    """Size check, authentication and error mapping for one unary handler."""
    def wrap(fn):
        @functools.wraps(fn)
        async def handler(self, request, context):
            try:
                self.refuse_unfit(request, context)
                return await fn(self, request, context)
            except Refused as e:
                await self.refuse(context, e)
            except commit.Denied as e:
                await self.refuse(context, Refused(grpc.StatusCode.PERMISSION_DENIED, str(e)))
            except commit.Malformed as e:
                await context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(e))
            except REDIS_DOWN as e:
                await context.abort(grpc.StatusCode.UNAVAILABLE, f"the coordinator cannot reach Redis: {e}")
        return handler
    return wrap


class TileQueue:
    def __init__(self, r, blocking, settings: Settings, tokens: TokenSource):
        self.r, self.blocking, self.s, self.token_source = r, blocking, settings, tokens
        self.mtls = settings.grpc_client_ca_file is not None

    # --- who calls -----------------------------------------------------------------------------

    def refuse_unfit(self, request, context) -> None:
        """A request over its limit or that did not parse is refused, but only to a caller
        with a worker token: anyone else hears UNAUTHENTICATED, as for any request."""
        if isinstance(request, Unfit):
            self.principal(context)
            raise request.refused

    def principal(self, context) -> str:
        """The caller's authenticated identity: its worker token's principal (and certificate)."""
        metadata = {k.lower(): v for k, v in context.invocation_metadata() or ()}
        tokens = self.token_source.current()  # re-read when the tokens file changes
        if tokens.configured:
            p = tokens.verify(bearer(metadata.get("authorization")))
            if p is None or p.role is not Role.WORKER:
                raise Refused(grpc.StatusCode.UNAUTHENTICATED, "a worker token is required "
                              "(metadata authorization: Bearer <token>)")
        else:
            p = ANONYMOUS
        name = p.name
        if self.mtls:
            cn = (context.auth_context() or {}).get("x509_common_name")
            if not cn:
                raise Refused(grpc.StatusCode.UNAUTHENTICATED, "a client certificate is required")
            name += "/cn=" + cn[0].decode(errors="replace")
        return name

    def caller(self, context, worker_id: str) -> lease.Caller:
        principal = self.principal(context)
        if not WORKER_ID.match(worker_id):
            raise Refused(grpc.StatusCode.INVALID_ARGUMENT,
                          "worker.worker_id: 1 to 128 of A-Z a-z 0-9 _ . : @ -")
        return lease.Caller(principal, worker_id)

    async def refuse(self, context, e: Refused) -> None:
        if e.code is grpc.StatusCode.PERMISSION_DENIED:
            try:
                await self.r.hincrby(keys.METRICS, "requests_denied", 1)
            except REDIS_DOWN:
                pass
        await context.abort(e.code, e.message)

    async def held(self, context, lease_id: str) -> dict:
        """The job fields of a lease the caller holds now; PERMISSION_DENIED otherwise."""
        principal = self.principal(context)
        try:
            task, secret = keys.parse_lease_id(lease_id)
        except ValueError:
            raise Refused(grpc.StatusCode.PERMISSION_DENIED, "lease_id: not a lease id") from None
        reply = await lua.holds(self.r, self.s, principal, task.id, keys.secret_hash(secret))
        if reply[0] != b"ok":
            raise Refused(grpc.StatusCode.PERMISSION_DENIED, f"lease {task.id} is not held by this caller")
        return {"scene_id": reply[1].decode(), "blobs": json.loads(reply[2])}

    # --- the RPCs --------------------------------------------------------------------------------

    @rpc("Lease")
    async def Lease(self, request, context):
        caller = self.caller(context, request.worker.worker_id)
        if len(request.photon_maps) > MAX_PHOTON_MAPS:
            raise Refused(grpc.StatusCode.INVALID_ARGUMENT, f"photon_maps: at most {MAX_PHOTON_MAPS}")
        return queue_pb2.LeaseReply(tasks=await lease.lease(self.r, self.blocking, self.s, caller, request))

    @rpc("GetScene")
    async def GetScene(self, request, context):
        job = await self.held(context, request.lease_id)
        if request.scene_id != job["scene_id"]:
            raise Refused(grpc.StatusCode.PERMISSION_DENIED, f"scene {request.scene_id[:64]} is not this task's")
        data = await self.r.get(keys.scene(job["scene_id"]))
        if data is None:
            await context.abort(grpc.StatusCode.NOT_FOUND, f"no scene {job['scene_id']}")
        return scene_reply(data, job["blobs"])

    async def GetBlob(self, request, context):
        try:
            self.refuse_unfit(request, context)
            job = await self.held(context, request.lease_id)
            if request.sha256 not in job["blobs"]:
                raise Refused(grpc.StatusCode.PERMISSION_DENIED, f"blob {request.sha256[:64]} is not this task's")
            key = keys.blob(request.sha256)
            total = await self.r.strlen(key)
            if not total:
                await context.abort(grpc.StatusCode.NOT_FOUND, f"no blob {request.sha256}")
            for start in range(0, total, BLOB_CHUNK):
                data = await self.r.getrange(key, start, start + BLOB_CHUNK - 1)
                yield queue_pb2.BlobChunk(data=data, total_size=total)
        except Refused as e:
            await self.refuse(context, e)
        except REDIS_DOWN as e:
            await context.abort(grpc.StatusCode.UNAVAILABLE, f"the coordinator cannot reach Redis: {e}")

    @rpc("Heartbeat")
    async def Heartbeat(self, request, context):
        caller = self.caller(context, request.worker.worker_id)
        if len(request.leases) > control.MAX_HEARTBEAT_LEASES:
            raise Refused(grpc.StatusCode.INVALID_ARGUMENT, f"leases: at most {control.MAX_HEARTBEAT_LEASES}")
        return queue_pb2.HeartbeatReply(leases=await control.heartbeat(self.r, self.s, caller, request))

    @rpc("Report")
    async def Report(self, request, context):
        caller = self.caller(context, request.worker_id)
        accepted, reason = await commit.report(self.r, self.s, caller, request)
        return queue_pb2.ReportReply(accepted=accepted, reason=reason)

    @rpc("ReportMany")
    async def ReportMany(self, request, context):
        """Each result committed as Report would, in order (two results of one tile
        then merge without conflict); a refusal answers that result alone."""
        if len(request.results) > MAX_BATCH_RESULTS:
            raise Refused(grpc.StatusCode.INVALID_ARGUMENT, f"results: at most {MAX_BATCH_RESULTS}")
        principal = self.principal(context)
        results = request.results
        outcomes: list = [None] * len(results)
        valid = []
        for i, res in enumerate(results):
            if WORKER_ID.match(res.worker_id):
                valid.append(i)
            else:
                outcomes[i] = commit.Malformed(f"results[{i}].worker_id: 1 to 128 of A-Z a-z 0-9 _ . : @ -")
        committed = await commit.report_many(self.r, self.s, [(lease.Caller(principal, results[i].worker_id),
                                                                results[i]) for i in valid])
        for i, outcome in zip(valid, committed):
            outcomes[i] = outcome
        denied = sum(isinstance(o, commit.Denied) for o in outcomes)
        if denied:
            await self.r.hincrby(keys.METRICS, "requests_denied", denied)
        return queue_pb2.ReportBatchReply(replies=[batch_reply(o) for o in outcomes])

    @rpc("Release")
    async def Release(self, request, context):
        caller = self.caller(context, request.worker.worker_id)
        await control.hand_back(self.r, self.s, caller, request.lease_id, request.attempt, costs_try=False)
        return queue_pb2.ReleaseReply()

    @rpc("Fail")
    async def Fail(self, request, context):
        caller = self.caller(context, request.worker.worker_id)
        if request.transient:
            await control.hand_back(self.r, self.s, caller, request.lease_id, request.attempt, costs_try=True,
                                    field=request.field, message=request.message)
        else:
            await control.fail_task(self.r, self.s, caller, request.lease_id, request.attempt, request.field,
                                    request.message)
        return queue_pb2.FailReply()


def batch_reply(outcome) -> queue_pb2.ReportReply:
    """A result's reply in a ReportBatchReply: a refusal carries the status code Report would have had."""
    if isinstance(outcome, commit.Denied):
        return queue_pb2.ReportReply(accepted=False, reason=str(outcome), code=grpc.StatusCode.PERMISSION_DENIED.value[0])
    if isinstance(outcome, commit.Malformed):
        return queue_pb2.ReportReply(accepted=False, reason=str(outcome), code=grpc.StatusCode.INVALID_ARGUMENT.value[0])
    accepted, reason = outcome
    return queue_pb2.ReportReply(accepted=accepted, reason=reason)


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def scene_reply(scene: bytes, blobs: list[str]) -> bytes:
    """GetSceneReply's wire form built around the stored scene bytes, which are a
    serialized Scene already: no parse and re-serialization of a big inline mesh."""
    parts = [b"\x0a", _varint(len(scene)), scene]  # field 1 (scene), length-delimited
    for sha in blobs:
        data = sha.encode()
        parts += [b"\x12", _varint(len(data)), data]  # field 2 (blobs)
    return b"".join(parts)


def _handlers(q: TileQueue) -> grpc.GenericRpcHandler:
    pb, unary = queue_pb2, grpc.unary_unary_rpc_method_handler

    def u(name, req, rep):
        return unary(getattr(q, name), request_deserializer=sized(name, req.FromString),
                     response_serializer=rep.SerializeToString)
    return grpc.method_handlers_generic_handler("snell.v1.TileQueue", {
        "Lease": u("Lease", pb.LeaseRequest, pb.LeaseReply),
        "GetScene": unary(q.GetScene, request_deserializer=sized("GetScene", pb.GetSceneRequest.FromString),
                          response_serializer=bytes),
        "GetBlob": grpc.unary_stream_rpc_method_handler(q.GetBlob,
                                                        request_deserializer=sized("GetBlob", pb.GetBlobRequest.FromString),
                                                        response_serializer=pb.BlobChunk.SerializeToString),
        "Heartbeat": u("Heartbeat", pb.HeartbeatRequest, pb.HeartbeatReply),
        "ReportMany": u("ReportMany", pb.ReportBatch, pb.ReportBatchReply),
        "Report": u("Report", pb.TileResult, pb.ReportReply),
        "Release": u("Release", pb.ReleaseRequest, pb.ReleaseReply),
        "Fail": u("Fail", pb.FailRequest, pb.FailReply),
    })


def server_credentials(s: Settings) -> grpc.ServerCredentials | None:
    if s.tls_cert_file is None:
        return None
    ca = s.grpc_client_ca_file.read_bytes() if s.grpc_client_ca_file else None
    return grpc.ssl_server_credentials([(s.tls_key_file.read_bytes(), s.tls_cert_file.read_bytes())],
                                       root_certificates=ca, require_client_auth=ca is not None)


class QueueServer:
    """The grpc.aio server with its own Redis clients ("grpc" for commands, "blocking"
    for the waits of Lease) and the loop that plans renders a lost step left due."""

    def __init__(self, settings: Settings, tokens: TokenSource | None = None):
        tokens = tokens or TokenSource(settings.tokens_file, settings.tokens)
        if not tokens.current().configured and not settings.insecure and not is_loopback(settings.grpc_host):
            raise SystemExit(f"refusing to serve gRPC on {settings.grpc_host} without worker tokens "
                             "(set tokens_file or tokens, or --insecure)")
        if settings.grpc_client_ca_file is not None and settings.tls_cert_file is None:
            raise SystemExit("grpc_client_ca_file (mTLS) needs tls_cert_file and tls_key_file")
        self.settings = settings
        self.r = redis_clients.connect(settings, "grpc")
        self.blocking = redis_clients.connect(settings, "blocking")
        self.server = grpc.aio.server(options=[("grpc.max_receive_message_length", MAX_REPORT),
                                               ("grpc.max_send_message_length", settings.max_upload_bytes + (1 << 20))])
        self.server.add_generic_rpc_handlers((_handlers(TileQueue(self.r, self.blocking, settings, tokens)),))
        address = f"{settings.grpc_host}:{settings.grpc_port}"
        credentials = server_credentials(settings)
        if credentials is None:
            self.server.add_insecure_port(address)
        else:
            self.server.add_secure_port(address, credentials)
        self._recovery: asyncio.Task | None = None

    async def start(self) -> None:
        await self.server.start()
        self._recovery = asyncio.create_task(self._recover())

    async def stop(self, grace: float | None = None) -> None:
        if self._recovery:
            self._recovery.cancel()
        await self.server.stop(grace)
        await self.r.aclose()
        await self.blocking.aclose()

    async def _recover(self) -> None:
        while True:
            await asyncio.sleep(RECOVER_EVERY_S)
            try:
                await progress.replan_due(self.r, self.settings)
            except REDIS_DOWN:
                pass
            except Exception:  # a bug must not end the loop that keeps renders moving
                log.exception("replanning failed")


def create_server(settings: Settings, tokens: TokenSource | None = None) -> QueueServer:
    """The TileQueue server; `tokens` shares the HTTP side's token source, so both see a reload."""
    return QueueServer(settings, tokens)
