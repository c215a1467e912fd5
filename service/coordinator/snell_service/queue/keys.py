"""Every Redis key, field and id format the service uses, in one place (arq's
constants.py), for Python and for the Lua scripts alike: each format is written
once, as a template, and lua_prelude() turns the templates into the Lua
functions the scripts build their keys with, so no script spells a key.

Ids:
- task id   "<job>/<render>/<pass>/<tile>"  names one tile task (its record, its lease);
- pass ref  "<job>/<render>/<pass>"         one progressive pass (its stream of tasks);
- lease id  "<task id>.<secret>"            what a worker holds: the secret is 128
  random bits, new on every delivery; Redis keeps only its SHA-256.
Job ids are hex and render names match [A-Za-z0-9_.-]{1,32}, so '/' separates
the parts unambiguously and the secret (hex) follows the last '.'.
"""
import hashlib
import re
import secrets
import string
from dataclasses import dataclass

PREFIX = "snell:"
GROUP = "workers"  # the consumer group of every pass stream; a lease is one of its pending entries

# --- key templates: name -> format (after PREFIX) --------------------------------------------------
TEMPLATES = {
    # Hash: the job record (status, size, tiles, seed, scene id, error, queued, renders_done).
    "job": "job:{job}",
    # Set: task ids of the job's leases in flight, so cancel drops them without a scan.
    "job_leases": "job:{job}:leases",
    # Stream: the job's tile and status events, read by /events on any coordinator.
    "events": "job:{job}:events",
    # Hash: one render's budget, schedule and progress (done:<pass> counts tiles per pass in flight).
    "render": "render:{job}:{render}",
    # List: one JSON point (elapsed_s, rel_error, samples) per completed pass.
    "history": "render:{job}:{render}:history",
    # Hash: tile index -> that tile's sum over pixels of var_of_mean / (mean^2 + eps).
    "tile_errors": "render:{job}:{render}:errors",
    # Hash: the render's merged sums, per tile (see the acc_* fields below).
    "accumulators": "render:{job}:{render}:acc",
    # Stream: one entry per tile of one pass (entry id 0-<tile+1>), read through GROUP.
    "pass_stream": "pass:{job}:{render}:{pass}",
    # Set: who leased tasks of one photon-mapping pass (each builds its map).
    "pass_builders": "pass:{job}:{render}:{pass}:builders",
    # Hash: a leased task's attempt, tries and, per recent attempt, its secret's hash and holder.
    "task": "task:{task}",
    # String: serialized snell.v1.Scene; the id is the sha256 of those bytes. Its refs: jobs using it.
    "scene": "scene:{scene}",
    "scene_refs": "scene:{scene}:refs",
    # String: uploaded mesh content by the sha256 of its bytes, and the number of jobs using it.
    "blob": "blob:{sha}",
    "blob_refs": "blob:{sha}:refs",
    # Zset: the job ids of one principal by created_at (what a user may list).
    "jobs_of": "owner:{owner}:jobs",
    # Set: one principal's jobs not yet final (the concurrent-jobs quota).
    "active_jobs_of": "owner:{owner}:active",
    # Zset: the sha256 of the blobs one principal uploaded (what it may read or refer to),
    # by when it last uploaded or used each; trimmed (store.grant_blobs).
    "blobs_of": "owner:{owner}:blob_grants",
    # String: the principal's theoretical arrival time in ms (GCRA rate limit, limits.py).
    "request_rate": "owner:{owner}:rate",
    # Hash: job id (or admission ticket) -> pixels x samples, the queued-work quota.
    "work_of": "owner:{owner}:work",
    # Zset: admission tickets of submissions being stored, by time in ms (they count against the quotas).
    "admissions_of": "owner:{owner}:admissions",
    # Hash: a worker's host, threads, memory, last call, leases held and throughput.
    "worker": "worker:{worker}",
    # Counter of tiles committed in one 10-second bucket, for the tiles/s gauge.
    "tiles_rate": "rate:tiles:{bucket}",
}
SINGLETONS = {
    "JOBS": "jobs",                  # zset: job id by created_at
    "JOB_STATUS_COUNTS": "jobs:status",  # hash: status -> number of jobs
    "METRICS": "metrics",            # hash: counter name -> value
    "GAUGES": "gauges",              # hash: gauge name -> value (tasks queued)
    "WORKERS": "workers",            # zset: worker id by last seen
    "OPEN": "open",                  # zset: pass refs with undelivered tasks, no affinity (pt), by queue order
    "OPEN_MAPS": "open:maps",        # zset: the same for passes with a photon map (pm): affinity applies
    "LEASES": "leases",              # zset: task id by lease deadline (ms, Redis clock); 0 = hand back now
    "SEQ": "seq",                    # counter: queue order of passes across jobs
    "DOORBELL": "doorbell",          # stream: one entry whenever tasks become leasable, to wake blocked Leases
    "REPLAN": "replan",              # zset: render ref -> when a pass completed and its plan is due
}
JOBS, JOB_STATUS_COUNTS, METRICS, GAUGES, WORKERS, OPEN, OPEN_MAPS, LEASES, SEQ, DOORBELL, REPLAN = (
    PREFIX + SINGLETONS[n] for n in ("JOBS", "JOB_STATUS_COUNTS", "METRICS", "GAUGES", "WORKERS", "OPEN",
                                     "OPEN_MAPS", "LEASES", "SEQ", "DOORBELL", "REPLAN"))

# --- field and id templates ---------------------------------------------------------------------------
FIELDS = {
    "done_field": "done:{pass}",        # render hash: tiles of that pass committed
    "secret_field": "s:{attempt}",      # task hash: SHA-256 of that attempt's lease secret
    "holder_field": "w:{attempt}",      # task hash: who holds that attempt (caller key)
    # accumulators: the tile's merged passes [0, next), and a pass committed before an
    # earlier one (a delta). Each stored blob has a version of its own, named by the
    # tile's state: a commit writes its blob under a new name with a plain HSET, before
    # the commit script, which adopts it or deletes it (queue/commit.py, "Staging").
    "acc_field": "{tile}#{version}",
    "delta_field": "{tile}@{pass}#{version}",
    # accumulators: "<next>;<p>:<v>,...;<v>": the first pass not merged yet, the later
    # passes stored as deltas (with their versions) and the merged sums' version ('' for
    # none yet); every change of the tile's sums changes it.
    "acc_state_field": "{tile}:state",
    "task_id": "{job}/{render}/{pass}/{tile}",
    "pass_ref": "{job}/{render}/{pass}",
    "render_ref": "{job}/{render}",
    "entry_id": "0-{tile1}",            # a pass stream entry; tile1 = tile + 1 (0-0 is not a valid id)
}


def _fill(template: str, **parts) -> str:
    return template.format(**parts)


def job(job_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["job"], job=job_id)


def job_leases(job_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["job_leases"], job=job_id)


def jobs_of(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["jobs_of"], owner=owner)


def active_jobs_of(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["active_jobs_of"], owner=owner)


def blobs_of(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["blobs_of"], owner=owner)


def request_rate(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["request_rate"], owner=owner)


def work_of(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["work_of"], owner=owner)


def admissions_of(owner: str) -> str:
    return PREFIX + _fill(TEMPLATES["admissions_of"], owner=owner)


def events(job_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["events"], job=job_id)


def render(job_id: str, name: str) -> str:
    return PREFIX + _fill(TEMPLATES["render"], job=job_id, render=name)


def history(job_id: str, name: str) -> str:
    return PREFIX + _fill(TEMPLATES["history"], job=job_id, render=name)


def tile_errors(job_id: str, name: str) -> str:
    return PREFIX + _fill(TEMPLATES["tile_errors"], job=job_id, render=name)


def accumulators(job_id: str, name: str) -> str:
    return PREFIX + _fill(TEMPLATES["accumulators"], job=job_id, render=name)


def pass_stream(job_id: str, name: str, pass_index: int) -> str:
    return PREFIX + _fill(TEMPLATES["pass_stream"], job=job_id, render=name, **{"pass": pass_index})


def pass_builders(job_id: str, name: str, pass_index: int) -> str:
    return PREFIX + _fill(TEMPLATES["pass_builders"], job=job_id, render=name, **{"pass": pass_index})


def task(task_id: str) -> str:
    """The task record of a task id (see task_id())."""
    return PREFIX + _fill(TEMPLATES["task"], task=task_id)


def scene(scene_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["scene"], scene=scene_id)


def scene_refs(scene_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["scene_refs"], scene=scene_id)


def blob(sha256: str) -> str:
    return PREFIX + _fill(TEMPLATES["blob"], sha=sha256)


def blob_refs(sha256: str) -> str:
    return PREFIX + _fill(TEMPLATES["blob_refs"], sha=sha256)


def worker(worker_id: str) -> str:
    return PREFIX + _fill(TEMPLATES["worker"], worker=worker_id)


def tiles_rate(bucket: int) -> str:
    return PREFIX + _fill(TEMPLATES["tiles_rate"], bucket=bucket)


def job_keys(job_id: str, renders: list[str]) -> list[str]:
    """Every key a job owns once its tasks are gone, so a final job expires as a whole
    (a fixed number per render, whatever the image size)."""
    out = [job(job_id), job_leases(job_id), events(job_id)]
    for name in renders:
        out += [render(job_id, name), history(job_id, name), tile_errors(job_id, name), accumulators(job_id, name)]
    return out


# --- fields ---------------------------------------------------------------------------------------------

def done_field(pass_index: int) -> str:
    return _fill(FIELDS["done_field"], **{"pass": pass_index})


DONE_FIELD = re.compile("^" + re.escape(FIELDS["done_field"]).replace(r"\{pass\}", r"(\d+)") + "$")


def secret_field(attempt: int) -> str:
    return _fill(FIELDS["secret_field"], attempt=attempt)


def holder_field(attempt: int) -> str:
    return _fill(FIELDS["holder_field"], attempt=attempt)


def acc_field(tile: int, version: str) -> str:
    return _fill(FIELDS["acc_field"], tile=tile, version=version)


def acc_state_field(tile: int) -> str:
    return _fill(FIELDS["acc_state_field"], tile=tile)


@dataclass(frozen=True)
class TileState:
    """A tile's accumulator state: the first pass not merged yet (next_pass), the later
    passes stored as deltas, each with its blob's version, and the merged sums' version
    ('' before the first merge)."""
    next_pass: int = 0
    pending: tuple[tuple[int, str], ...] = ()
    version: str = ""

    def acc_field(self, tile: int) -> str | None:
        """Where the merged sums are (None: no pass merged yet)."""
        return acc_field(tile, self.version) if self.version else None

    def delta_fields(self, tile: int, passes) -> list[str]:
        versions = dict(self.pending)
        return [delta_field(tile, p, versions[p]) for p in passes]

    def text(self) -> str:
        return f"{self.next_pass};{','.join(f'{p}:{v}' for p, v in sorted(self.pending))};{self.version}"


def acc_state(next_pass: int, pending, version: str) -> str:
    """The state's text: pending is (pass, version) pairs."""
    return TileState(next_pass, tuple(sorted(pending)), version).text()


def parse_acc_state(text: bytes | str | None) -> TileState:
    """A tile's state from its text; TileState() before its first result."""
    if not text:
        return TileState()
    head, pending, version = (text.decode() if isinstance(text, bytes) else text).split(";")
    pairs = tuple(sorted((int(p), v) for p, _, v in (x.partition(":") for x in pending.split(",") if x)))
    return TileState(int(head), pairs, version)


def new_version() -> str:
    """A stored blob's version: random, so that two commits of one tile (a retried or a
    stale result, or two coordinators') never stage their bytes under one name."""
    return secrets.token_hex(8)


def delta_field(tile: int, pass_index: int, version: str) -> str:
    return _fill(FIELDS["delta_field"], tile=tile, version=version, **{"pass": pass_index})


def entry_id(tile: int) -> str:
    return _fill(FIELDS["entry_id"], tile1=tile + 1)


# --- ids ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TaskRef:
    job_id: str
    render: str
    pass_index: int
    tile: int

    @property
    def id(self) -> str:
        return task_id(self.job_id, self.render, self.pass_index, self.tile)


def task_id(job_id: str, name: str, pass_index: int, tile: int) -> str:
    return _fill(FIELDS["task_id"], job=job_id, render=name, tile=tile, **{"pass": pass_index})


def pass_ref(job_id: str, name: str, pass_index: int) -> str:
    return _fill(FIELDS["pass_ref"], job=job_id, render=name, **{"pass": pass_index})


def render_ref(job_id: str, name: str) -> str:
    return _fill(FIELDS["render_ref"], job=job_id, render=name)


_PART = {"job": r"([0-9a-f]{1,64})", "render": r"([A-Za-z0-9_.-]{1,32})", "pass": r"(\d{1,9})", "tile": r"(\d{1,9})"}


def _id_regex(template: str) -> re.Pattern:
    pattern = re.escape(template)
    for name, group in _PART.items():
        pattern = pattern.replace(re.escape("{" + name + "}"), group)
    return re.compile("^" + pattern + "$")


_TASK_ID = _id_regex(FIELDS["task_id"])
_RENDER_REF = _id_regex(FIELDS["render_ref"])
SECRET_HEX = 32  # 128 bits
_LEASE_ID = re.compile(r"^(.+)\.([0-9a-f]{%d})$" % SECRET_HEX)


def parse_task_id(text: str) -> TaskRef:
    """The parts of a task id; ValueError if it is not one."""
    m = _TASK_ID.match(text)
    if not m:
        raise ValueError(f"not a task id: {text[:100]!r}")
    return TaskRef(m[1], m[2], int(m[3]), int(m[4]))


def parse_render_ref(text: str) -> tuple[str, str]:
    m = _RENDER_REF.match(text)
    if not m:
        raise ValueError(f"not a render ref: {text[:100]!r}")
    return m[1], m[2]


def new_secret() -> str:
    return secrets.token_hex(SECRET_HEX // 2)


def secret_hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def lease_id(task: str, secret: str) -> str:
    return f"{task}.{secret}"


def parse_lease_id(text: str) -> tuple[TaskRef, str]:
    """(task, secret) of a lease id; ValueError if it is not one."""
    m = _LEASE_ID.match(text)
    if not m:
        raise ValueError(f"not a lease id: {text[:100]!r}")
    return parse_task_id(m[1]), m[2]


# --- Lua ------------------------------------------------------------------------------------------------

def _lua_function(name: str, template: str, prefixed: bool) -> str:
    """A Lua function that fills `template` from its arguments, in the order they appear."""
    parts, args = [], []
    for literal, field, _spec, _conv in string.Formatter().parse(template):
        if literal:
            assert "'" not in literal and "\\" not in literal
            parts.append(f"'{literal}'")
        if field is not None:
            arg = "a_" + field
            if arg not in args:
                args.append(arg)
            parts.append(arg)
    if prefixed:
        parts.insert(0, "P")
    return f"local function K_{name}({', '.join(args)}) return {' .. '.join(parts)} end"


_LUA_MAGIC = re.compile(r"([().%+\-*?\[\]^$])")


def _lua_parser(name: str, template: str) -> str:
    """A Lua function returning the parts of an id of `template` (numbers as numbers), or nil."""
    pattern, fields = "", []
    for literal, field, _spec, _conv in string.Formatter().parse(template):
        pattern += _LUA_MAGIC.sub(r"%\1", literal)
        if field is not None:
            numeric = field in ("pass", "tile", "tile1", "attempt")
            pattern += "(%d+)" if numeric else "([^/]+)"
            fields.append(f"tonumber(m{len(fields) + 1})" if numeric else f"m{len(fields) + 1}")
    ms = ", ".join(f"m{i + 1}" for i in range(len(fields)))
    return (f"local function parse_{name}(s) local {ms} = string.match(s, '^{pattern}$') "
            f"if not m1 then return nil end return {', '.join(fields)} end")


def lua_prelude() -> str:
    """Lua definitions of every key, field and id format above: P (the prefix), the
    singletons as K_NAME, and K_<name>(parts...) functions taking parts in template order."""
    lines = [f"local P = '{PREFIX}'", f"local GROUP = '{GROUP}'"]
    lines += [f"local K_{name} = '{PREFIX}{suffix}'" for name, suffix in SINGLETONS.items()]
    lines += [_lua_function(name, t, True) for name, t in TEMPLATES.items()]
    lines += [_lua_function(name, t, False) for name, t in FIELDS.items()]
    lines += [_lua_parser(name, FIELDS[name]) for name in ("task_id", "pass_ref", "render_ref", "entry_id")]
    return "\n".join(lines) + "\n"
