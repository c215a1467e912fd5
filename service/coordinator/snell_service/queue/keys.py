"""Every Redis key the service uses, in one place (arq's constants.py)."""

PREFIX = "snell:"

# One stream of tile tasks for every job, read by one consumer group; a lease is
# a pending entry of that group, its consumer the worker id.
TASKS = PREFIX + "tasks"
GROUP = "workers"

JOBS = PREFIX + "jobs"                      # zset: job id by created_at
JOB_STATUS_COUNTS = PREFIX + "jobs:status"  # hash: status -> number of jobs
METRICS = PREFIX + "metrics"                # hash: counter name -> value
WORKERS = PREFIX + "workers"                # zset: worker id by last seen


def job(job_id: str) -> str:
    """Hash: the job record (status, size, tiles, seed, scene id, error)."""
    return f"{PREFIX}job:{job_id}"


def jobs_of(owner: str) -> str:
    """Zset: the job ids of one principal by created_at (what a user may list)."""
    return f"{PREFIX}owner:{owner}:jobs"


def active_jobs_of(owner: str) -> str:
    """Set: one principal's jobs not yet final (the concurrent-jobs quota)."""
    return f"{PREFIX}owner:{owner}:active"


def job_entries(job_id: str) -> str:
    """Hash: stream entry id -> task id of the job's queued and leased tasks, so cancel can remove them."""
    return f"{PREFIX}job:{job_id}:entries"


def events(job_id: str) -> str:
    """Stream: the job's tile and status events, read by /events on any coordinator."""
    return f"{PREFIX}job:{job_id}:events"


def render(job_id: str, name: str) -> str:
    """Hash: one render's budget, schedule and progress."""
    return f"{PREFIX}render:{job_id}:{name}"


def history(job_id: str, name: str) -> str:
    """List: one JSON point (elapsed_s, rel_error, samples) per completed pass."""
    return f"{PREFIX}render:{job_id}:{name}:history"


def tile_errors(job_id: str, name: str) -> str:
    """Hash: tile index -> that tile's sum over pixels of var_of_mean / (mean^2 + eps)."""
    return f"{PREFIX}render:{job_id}:{name}:errors"


def accumulator(job_id: str, name: str, tile: int) -> str:
    """Hash: one tile's merged sums (float64 bytes) and sample counts (uint64 bytes)."""
    return f"{PREFIX}acc:{job_id}:{name}:{tile}"


def task(task_id: str) -> str:
    """Hash: a queued or leased task's entry id, current attempt and tries; deleted once done."""
    return f"{PREFIX}task:{task_id}"


def task_id(job_id: str, name: str, pass_index: int, tile: int | str) -> str:
    """Also the lease id workers quote: names the task, its attempt travels beside it."""
    return f"{job_id}/{name}/{pass_index}/{tile}"


def task_prefix(job_id: str, name: str, pass_index: int) -> str:
    """task(task_id(job, name, pass, tile)) is this followed by the tile index (used by Lua)."""
    return task(task_id(job_id, name, pass_index, ""))


def scene(scene_id: str) -> str:
    """String: serialized snell.v1.Scene; the id is the sha256 of those bytes."""
    return f"{PREFIX}scene:{scene_id}"


def blob(sha256: str) -> str:
    """String: uploaded mesh content, by the sha256 of its bytes."""
    return f"{PREFIX}blob:{sha256}"


def worker(worker_id: str) -> str:
    """Hash: a worker's host, threads, last heartbeat, current lease and throughput."""
    return f"{PREFIX}worker:{worker_id}"


def tiles_rate(bucket: int) -> str:
    """Counter of tiles committed in one 10-second bucket, for the tiles/s gauge."""
    return f"{PREFIX}rate:tiles:{bucket}"


def job_keys(job_id: str, renders: list[str], tiles: int) -> list[str]:
    """Every key a job owns once its tasks are gone, so a final job can expire as a whole."""
    keys = [job(job_id), job_entries(job_id), events(job_id)]
    for name in renders:
        keys += [render(job_id, name), history(job_id, name), tile_errors(job_id, name)]
        keys += [accumulator(job_id, name, t) for t in range(tiles)]
    return keys


# --- API limits and ownership (snell_service/limits.py, api/routes/blobs.py) ---

def blobs_of(owner: str) -> str:
    """Set: the sha256 of every blob one principal uploaded (what it may read or refer to)."""
    return f"{PREFIX}owner:{owner}:blobs"


def request_rate(owner: str) -> str:
    """String: the principal's theoretical arrival time in ms (GCRA rate limit)."""
    return f"{PREFIX}owner:{owner}:rate"


def work_of(owner: str) -> str:
    """Hash: job id (or admission ticket) -> pixels x samples, the queued-work quota."""
    return f"{PREFIX}owner:{owner}:work"


def admissions_of(owner: str) -> str:
    """Zset: admission tickets of submissions being stored, by time in ms (they count against the quotas)."""
    return f"{PREFIX}owner:{owner}:admissions"
