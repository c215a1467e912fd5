"""Per-principal limits, kept in Redis so that every coordinator agrees:
a request rate (GCRA: a sustained rate with a burst), and at submit time the
number of unfinished jobs and their queued work (pixels x samples).

Admission is atomic: a Lua script counts the principal's active jobs, plus the
tickets of submissions still being stored, and reserves a ticket when the new
job fits. Once the job is stored its work is recorded under its id and the
ticket dropped; a ticket left behind by a crash expires after TICKET_TTL_MS.
"""
import secrets
from dataclasses import dataclass

from redis.asyncio import Redis

from .core.config import Settings
from .errors import InputError
from .job_request import JobSpec
from .queue import keys

TICKET_TTL_MS = 30_000

# KEYS[1]: the principal's GCRA key. ARGV: emission interval (ms), burst tolerance (ms).
# Returns 0 when the request may go ahead, else how many ms until it would.
RATE = """
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
local interval, tolerance = tonumber(ARGV[1]), tonumber(ARGV[2])
local tat = tonumber(redis.call('GET', KEYS[1]) or now)
if tat < now then tat = now end
local wait = tat + interval - tolerance - now
if wait > 0 then return math.ceil(wait) end
redis.call('SET', KEYS[1], tostring(tat + interval), 'PX', math.ceil(tat + interval - now) + 1000)
return 0
"""

# KEYS: active jobs (set), work (hash), admission tickets (zset).
# ARGV: max jobs, max work, this job's work, ticket, ticket TTL (ms); a max of 0 is no limit.
# Returns {0} when admitted (the ticket reserved), {1, jobs} over the jobs limit,
# {2, work} over the work limit; work entries of jobs no longer active are dropped.
ADMIT = """
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
redis.call('ZREMRANGEBYSCORE', KEYS[3], '-inf', now - tonumber(ARGV[5]))
local live = {}
for _, id in ipairs(redis.call('SMEMBERS', KEYS[1])) do live[id] = true end
for _, id in ipairs(redis.call('ZRANGE', KEYS[3], 0, -1)) do live[id] = true end
local work = 0
local entries = redis.call('HGETALL', KEYS[2])
for i = 1, #entries, 2 do
  if live[entries[i]] then work = work + tonumber(entries[i + 1]) else redis.call('HDEL', KEYS[2], entries[i]) end
end
local jobs = redis.call('SCARD', KEYS[1]) + redis.call('ZCARD', KEYS[3])
local max_jobs, max_work, job_work = tonumber(ARGV[1]), tonumber(ARGV[2]), tonumber(ARGV[3])
if max_jobs > 0 and jobs >= max_jobs then return {1, tostring(jobs)} end
if max_work > 0 and work + job_work > max_work then return {2, tostring(work)} end
redis.call('ZADD', KEYS[3], now, ARGV[4])
redis.call('HSET', KEYS[2], ARGV[4], ARGV[3])
return {0}
"""


class TooMany(InputError):
    """429 with the seconds to wait before trying again (the Retry-After header)."""

    def __init__(self, field: str, message: str, retry_after_s: int):
        super().__init__(field, message, 429)
        self.retry_after_s = max(1, int(retry_after_s))

    def __reduce__(self):
        return type(self), (self.field, self.message, self.retry_after_s)


async def check_rate(r: Redis, settings: Settings, principal: str) -> None:
    """One request of `principal`; a TooMany past the sustained rate plus its burst."""
    if settings.rate_limit_rps <= 0:
        return
    interval = 1000.0 / settings.rate_limit_rps
    wait_ms = await r.eval(RATE, 1, keys.request_rate(principal), interval, interval * settings.rate_limit_burst)
    if wait_ms:
        raise TooMany("", f"over {settings.rate_limit_rps:g} requests per second "
                          f"(burst {settings.rate_limit_burst}) for {principal}", -(-int(wait_ms) // 1000))


def job_work(spec: JobSpec, settings: Settings) -> int:
    """Pixels x samples the job asks for; an open-ended render counts quota_open_samples."""
    pixels = spec.width * spec.height
    return sum(pixels * (int(r.budget_value) if r.budget_kind in ("spp", "passes") else settings.quota_open_samples)
               for r in spec.renders)


@dataclass
class Admission:
    owner: str
    ticket: str
    work: int


async def admit(r: Redis, settings: Settings, owner: str, work: int) -> Admission:
    """Reserve room for one more job of `owner`, or raise TooMany (or a 422 for a job
    that could never fit)."""
    if settings.quota_work and work > settings.quota_work:
        raise InputError("renders", f"the job is {work:.3g} pixel-samples, over the limit of "
                                    f"{settings.quota_work:.3g} one principal may have queued")
    ticket = "admit-" + secrets.token_hex(8)
    verdict = await r.eval(ADMIT, 3, keys.active_jobs_of(owner), keys.work_of(owner), keys.admissions_of(owner),
                           settings.quota_jobs, settings.quota_work, work, ticket, TICKET_TTL_MS)
    if verdict[0] == 1:
        raise TooMany("", f"{owner} has {int(verdict[1])} unfinished jobs, the most allowed "
                          f"({settings.quota_jobs}); wait for one to end", settings.quota_retry_after_s)
    if verdict[0] == 2:
        raise TooMany("", f"{owner} has {float(verdict[1]):.3g} pixel-samples queued; this job's {work:.3g} "
                          f"would pass the limit of {settings.quota_work:.3g}", settings.quota_retry_after_s)
    return Admission(owner, ticket, work)


async def settle(r: Redis, admission: Admission, job_id: str | None) -> None:
    """The job is stored (job_id) or was not (None): its work moves from the ticket to the job."""
    async with r.pipeline(transaction=True) as pipe:
        if job_id is not None:
            pipe.hset(keys.work_of(admission.owner), job_id, admission.work)
        pipe.hdel(keys.work_of(admission.owner), admission.ticket)
        pipe.zrem(keys.admissions_of(admission.owner), admission.ticket)
        await pipe.execute()
