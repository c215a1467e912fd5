"""The queue's Lua scripts: each RPC's Redis work is one script, so it is one
round trip and atomic (no WATCH, nothing to retry on contention).

Every script starts with the same prelude: the key, field and id formats of
keys.py (generated from its templates, so no key is spelled here), the common
arguments (ARGV[1..4], see common_args()) and the routines several scripts
share: the clock, events, queueing a pass, dropping a pass, recording a worker,
and ending a job. Scripts read keys they compute from their arguments: fine on
one Redis (the service's design), not on Redis Cluster.

Redis runs scripts with effects replication, so TIME may be read before writes,
and the lease deadlines of every coordinator come from one clock, Redis's.
"""
import hashlib

from redis.asyncio import Redis
from redis.exceptions import NoScriptError

from ..core.config import Settings
from . import keys
from .events import MAXLEN as EVENTS_MAXLEN
from .status import FINAL, JobStatus

FORGET_WORKER_S = 3600  # a worker record not refreshed for an hour expires
KEEP_SECRETS = 4        # a task record keeps the secrets and holders of its last attempts

LIBRARY = r"""
local RETENTION = tonumber(ARGV[1])
local LEASE_MS = tonumber(ARGV[2])
local MAX_TRIES = tonumber(ARGV[3])
local UNREFERENCED_TTL = tonumber(ARGV[4])

local function num(v, default)
  if v == false or v == nil or v == '' then return default end
  return tonumber(v)
end

-- Redis's clock: seconds (float), its text, and milliseconds (integer).
local function clock()
  local t = redis.call('TIME')
  local s = tonumber(t[1]) + tonumber(t[2]) / 1e6
  return s, string.format('%.6f', s), tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
end

local function add_event(job, kind, data)
  redis.call('XADD', K_events(job), 'MAXLEN', '~', EVENTS_MAXLEN, '*', 'type', kind, 'data', data or '{}')
end

local function ring()
  redis.call('XADD', K_DOORBELL, 'MAXLEN', '~', 100, '*', 'n', 1)
end

-- Queue every tile of one pass: a stream of its own (entry 0-<tile+1>) with the group,
-- listed as open in queue order (SEQ) so leases see passes first in, first out.
local function enqueue_pass(job, name, pass, tiles, maps)
  local sk = K_pass_stream(job, name, pass)
  redis.call('DEL', sk)
  for t = 0, tiles - 1 do redis.call('XADD', sk, K_entry_id(t + 1), 't', '') end
  redis.call('XGROUP', 'CREATE', sk, GROUP, '0')
  local open = K_OPEN
  if maps then open = K_OPEN_MAPS end
  redis.call('ZADD', open, redis.call('INCR', K_SEQ), K_pass_ref(job, name, pass))
  redis.call('HINCRBY', K_job(job), 'tasks_queued', tiles)
  redis.call('HINCRBY', K_GAUGES, 'tasks_queued', tiles)
  redis.call('HINCRBY', K_METRICS, 'tasks_enqueued', tiles)
  ring()
end

-- The pass is complete or its job is over: nothing of it is leasable any more.
local function drop_pass(job, name, pass)
  local ref = K_pass_ref(job, name, pass)
  redis.call('ZREM', K_OPEN, ref)
  redis.call('ZREM', K_OPEN_MAPS, ref)
  redis.call('UNLINK', K_pass_stream(job, name, pass), K_pass_builders(job, name, pass))
end

-- A worker called: its record, refreshed (ARGV from `at`: id, principal, host, threads,
-- version, memory budget, rss).
local function seen(at, nows, now)
  local id = ARGV[at]
  local wk = K_worker(id)
  redis.call('HSET', wk, 'worker_id', id, 'principal', ARGV[at + 1], 'host', ARGV[at + 2],
             'threads', ARGV[at + 3], 'version', ARGV[at + 4], 'memory_budget_bytes', ARGV[at + 5],
             'rss_bytes', ARGV[at + 6], 'last_seen', nows)
  redis.call('EXPIRE', wk, FORGET_WORKER_S)
  redis.call('ZADD', K_WORKERS, now, id)
  return wk
end

-- One job fewer uses a scene or blob; the last one to end starts its expiry.
local function release(refs_key, key)
  if redis.call('DECR', refs_key) <= 0 then
    redis.call('DEL', refs_key)
    if RETENTION > 0 then redis.call('EXPIRE', key, RETENTION) end
  end
end

-- The task is no longer leased (done, or its job over).
local function forget_task(job, tid)
  redis.call('ZREM', K_LEASES, tid)
  redis.call('DEL', K_task(tid))
  redis.call('SREM', K_job_leases(job), tid)
end

-- Final status for a job: O(renders x passes in flight + leases in flight), whatever
-- its size. Queued tasks go with their pass streams; leased ones with their records.
local function end_job(job, status, field, message)
  local jk = K_job(job)
  local f = redis.call('HMGET', jk, 'status', 'owner', 'renders', 'tasks_queued', 'scene_id', 'blobs')
  if not f[1] or FINAL[f[1]] then return 0 end
  local _, nows = clock()
  redis.call('HSET', jk, 'status', status, 'error_field', field, 'error_message', message, 'finished_at', nows,
             'tasks_queued', 0)
  redis.call('HINCRBY', K_JOB_STATUS_COUNTS, f[1], -1)
  redis.call('HINCRBY', K_JOB_STATUS_COUNTS, status, 1)
  redis.call('SREM', K_active_jobs_of(f[2]), job)
  local renders = cjson.decode(f[3])
  for _, name in ipairs(renders) do
    local rk = K_render(job, name)
    local r = redis.call('HMGET', rk, 'passes_done', 'enqueued', 'status')
    for p = num(r[1], 0), num(r[2], 0) - 1 do drop_pass(job, name, p) end
    if not FINAL[r[3]] then redis.call('HSET', rk, 'status', status, 'finished_at', nows) end
    redis.call('ZREM', K_REPLAN, K_render_ref(job, name))
  end
  local queued = num(f[4], 0)
  local dropped = queued
  for _, tid in ipairs(redis.call('SMEMBERS', K_job_leases(job))) do
    forget_task(job, tid)
    dropped = dropped + 1
  end
  if queued > 0 then redis.call('HINCRBY', K_GAUGES, 'tasks_queued', -queued) end
  if dropped > 0 then redis.call('HINCRBY', K_METRICS, 'tasks_dropped', dropped) end
  add_event(job, 'end')
  release(K_scene_refs(f[5]), K_scene(f[5]))
  for _, sha in ipairs(cjson.decode(f[6] or '[]')) do release(K_blob_refs(sha), K_blob(sha)) end
  if RETENTION > 0 then
    redis.call('EXPIRE', jk, RETENTION)
    redis.call('EXPIRE', K_events(job), RETENTION)
    for _, name in ipairs(renders) do
      for _, k in ipairs({K_render(job, name), K_history(job, name), K_tile_errors(job, name),
                          K_accumulators(job, name)}) do
        redis.call('EXPIRE', k, RETENTION)
      end
    end
  end
  return 1
end

-- Whether the caller holds task `tid` at `attempt` with the secret hashed `h`:
-- 'ok', or why not ('done': no such task; 'denied': not this caller's or a wrong
-- secret; 'stale': an earlier attempt of this caller). Also returns the current attempt.
local function check_holder(tid, attempt, h, caller)
  local tk = K_task(tid)
  local t = redis.call('HMGET', tk, 'attempt', K_secret_field(attempt), K_holder_field(attempt))
  if not t[1] then return 'done', 0 end
  if t[2] ~= h or t[3] ~= caller then return 'denied', tonumber(t[1]) end
  if tonumber(t[1]) ~= attempt then return 'stale', tonumber(t[1]) end
  return 'ok', attempt
end

-- What building a photon map costs, measured on the render's own tiles. COMMIT notes
-- each tile's render seconds apart for tiles whose render built their pass's map
-- (a tile that finds no map builds it first, inside its render) and for tiles that
-- found it built; build_cost is the difference of the means in tiles of the second
-- kind: the extra time a worker spends on a pass it has to build, which is what
-- stealing tiles of a pass another worker builds costs (the lease script's
-- steal_share). Both sides are wall seconds on the workers that rendered them, so
-- the ratio holds whatever their thread counts.
local function note_tile_time(rk, seconds, built)
  if built then
    redis.call('HINCRBYFLOAT', rk, 'map_tile_s', seconds)
    redis.call('HINCRBY', rk, 'map_tiles', 1)
  else
    redis.call('HINCRBYFLOAT', rk, 'plain_tile_s', seconds)
    redis.call('HINCRBY', rk, 'plain_tiles', 1)
  end
end

-- In tiles; 0 while either kind is unmeasured (a build then counts as free: the
-- first tiles of a job are no reason to hold back a worker).
local function build_cost(rk)
  local f = redis.call('HMGET', rk, 'map_tile_s', 'map_tiles', 'plain_tile_s', 'plain_tiles')
  local map_n, plain_n = num(f[2], 0), num(f[4], 0)
  if map_n == 0 or plain_n == 0 then return 0 end
  local tile = num(f[3], 0) / plain_n
  if tile <= 0 then return 0 end
  return math.max(0, (num(f[1], 0) / map_n - tile) / tile)
end

-- Why a job's leases may not go on ('' if they may).
local function job_problem(job)
  local f = redis.call('HMGET', K_job(job), 'status', 'error_message')
  if not f[1] then return 'job gone' end
  if f[1] == S.CANCELLED then return 'cancelled by the user' end
  if f[1] == S.FAILED then return 'failed: ' .. (f[2] or '') end
  if f[1] == S.DONE then return 'done: the job is complete' end
  return ''
end
"""

# Lease up to n tasks for one worker: expired or handed-back leases first (attempt + 1),
# then new tasks, preferring passes whose photon map the worker holds, then the
# oldest pass no live worker builds (and every pt pass, in queue order), and only then
# stealing from a pass another worker builds: as many tiles as end that pass sooner
# though the thief builds its map again (steal_share), or none. One batch holds tasks
# of one job, so a bad job cannot hold a good job's tiles hostage in a worker's queue.
# A batch is also at most the job's fair share of what is left queued (queued tasks
# over live workers, rounded up), so that at the end of a job no worker sits on
# tasks another worker could be rendering. ARGV[5] caller, [6..12] worker, [13] n,
# [14] number of held maps m, then m pass refs, then n secret hashes, then the time
# after which a worker counts as live. Returns {tasks, doorbell id}; a task is {task id,
# attempt, slot, width, height, tile_size, seed, scene_id, config, cap, budget
# kind, budget value, total units, tail from, tail cap}.
LEASE = r"""
local caller = ARGV[5]
local wid = ARGV[6]
local n = tonumber(ARGV[13])
local nmaps = tonumber(ARGV[14])
local held = {}
for i = 1, nmaps do held[ARGV[14 + i]] = true end
local hashes = 14 + nmaps
local live_after = ARGV[hashes + n + 1]
local now, nows, now_ms = clock()
local wk = seen(6, nows, now)
local out = {}
local batch_job = nil

local function start(job, name)
  local rk = K_render(job, name)
  if redis.call('HSETNX', rk, 'started_at', nows) == 1 then redis.call('HSET', rk, 'status', S.RUNNING) end
  local jk = K_job(job)
  if redis.call('HGET', jk, 'status') == S.QUEUED then
    redis.call('HSET', jk, 'status', S.RUNNING)
    redis.call('HINCRBY', K_JOB_STATUS_COUNTS, S.QUEUED, -1)
    redis.call('HINCRBY', K_JOB_STATUS_COUNTS, S.RUNNING, 1)
    add_event(job, 'status')
  end
end

local function grant(job, name, pass, tile, attempt, tries)
  local slot = #out + 1
  local tid = K_task_id(job, name, pass, tile)
  local tk = K_task(tid)
  redis.call('HSET', tk, 'attempt', attempt, 'tries', tries, 'released', 0,
             K_secret_field(attempt), ARGV[hashes + slot], K_holder_field(attempt), caller)
  if attempt > KEEP_SECRETS then
    redis.call('HDEL', tk, K_secret_field(attempt - KEEP_SECRETS), K_holder_field(attempt - KEEP_SECRETS))
  end
  redis.call('ZADD', K_LEASES, now_ms + LEASE_MS, tid)
  redis.call('SADD', K_job_leases(job), tid)
  redis.call('HINCRBY', K_job(job), 'leases', 1)
  local j = redis.call('HMGET', K_job(job), 'width', 'height', 'tile_size', 'seed', 'scene_id')
  local r = redis.call('HMGET', K_render(job, name), 'config', 'cap', 'budget_kind', 'budget_value', 'total_units',
                       'tail_from', 'tail_cap')
  out[slot] = {tid, attempt, slot, j[1], j[2], j[3], j[4], j[5], r[1], r[2], r[3], r[4], r[5] or '', r[6] or '',
               r[7] or ''}
  batch_job = job
end

-- 1. Leases whose deadline passed (the worker stopped heartbeating) or handed back (deadline 0).
for _, tid in ipairs(redis.call('ZRANGEBYSCORE', K_LEASES, '-inf', now_ms, 'LIMIT', 0, 4 * n)) do
  if #out >= n then break end
  local job, name, pass, tile = parse_task_id(tid)
  local t = redis.call('HMGET', K_task(tid), 'attempt', 'tries', 'released', 'last_field', 'last_message')
  if not t[1] or job_problem(job) ~= '' then
    forget_task(job, tid)
  elseif batch_job == nil or batch_job == job then
    local released = t[3] == '1'
    local tries = tonumber(t[2])
    if not released then tries = tries + 1 end
    if tries >= MAX_TRIES then
      local index = redis.call('HGET', K_render(job, name), 'index') or '0'
      local why = 'tile ' .. tile .. ' of render \'' .. name .. '\' pass ' .. pass .. ' was lost ' .. tries ..
                  ' times (max_tries ' .. MAX_TRIES .. ')'
      if t[5] and t[5] ~= '' then why = why .. '; last failure: ' .. t[5] end
      local field = t[4]
      if not field or field == '' then field = 'renders[' .. index .. ']' end
      end_job(job, S.FAILED, field, why)
    else
      redis.call('XCLAIM', K_pass_stream(job, name, pass), GROUP, wid, 0, K_entry_id(tile + 1), 'JUSTID')
      if released then redis.call('HINCRBY', K_METRICS, 'tasks_handed_back', 1)
      else redis.call('HINCRBY', K_METRICS, 'tasks_reclaimed', 1) end
      redis.call('HINCRBY', K_METRICS, 'tasks_leased', 1)
      grant(job, name, pass, tile, tonumber(t[1]) + 1, tries)
    end
  end
end

-- 2. New tasks of one pass, up to `want`; false when the pass has none left.
local function take(ref, want, maps)
  local job, name, pass = parse_pass_ref(ref)
  if job_problem(job) ~= '' then
    drop_pass(job, name, pass)
    return
  end
  local ok, reply = pcall(redis.call, 'XREADGROUP', 'GROUP', GROUP, wid, 'COUNT', want, 'STREAMS',
                          K_pass_stream(job, name, pass), '>')
  local got = 0
  if ok and reply then
    start(job, name)
    for _, e in ipairs(reply[1][2]) do
      grant(job, name, pass, parse_entry_id(e[1]) - 1, 1, 0)
      got = got + 1
    end
  end
  if got < want then
    redis.call('ZREM', K_OPEN, ref)
    redis.call('ZREM', K_OPEN_MAPS, ref)
  end
  if got > 0 then
    redis.call('HINCRBY', K_job(job), 'tasks_queued', -got)
    redis.call('HINCRBY', K_GAUGES, 'tasks_queued', -got)
    redis.call('HINCRBY', K_METRICS, 'tasks_leased', got)
    if maps then redis.call('SADD', K_pass_builders(job, name, pass), wid) end
  end
end

-- Live workers other than the caller that build the map of a pass (its builders set;
-- one that stopped calling builds nothing, and its pass counts as nobody's).
local function other_builders(bk)
  local k = 0
  for _, w in ipairs(redis.call('SMEMBERS', bk)) do
    local seen_at = w ~= wid and redis.call('ZSCORE', K_WORKERS, w)
    if seen_at and tonumber(seen_at) >= tonumber(live_after) then k = k + 1 end
  end
  return k
end

-- How many queued tiles of a pass that k other workers build the caller should steal.
-- Stealing makes the caller build the pass's map as well, which takes as long as c of
-- the render's tiles (build_cost). With q tiles queued, the pass ends soonest when the
-- caller's build and share s take as long as the builders' shares of the rest:
-- c + s = (q - s) / k, so s = (q - k c) / (k + 1). Below one tile stealing does not end
-- the pass sooner than leaving it to its builders (even one stolen tile ends later
-- than they would: q <= k (c + 1)), and only costs a build; then the caller waits for
-- a pass of its own (or for one to be queued). More than s would make the caller the
-- last to finish the pass, so s caps its batch. q leaves out the tiles the builders
-- hold (they render those anyway), so the rule errs toward not building twice.
local function steal_share(job, name, pass, k)
  local sk = K_pass_stream(job, name, pass)
  local ok, pending = pcall(redis.call, 'XPENDING', sk, GROUP)
  if not ok then return 0 end
  local q = redis.call('XLEN', sk) - pending[1]
  return math.floor((q - k * build_cost(K_render(job, name))) / (k + 1))
end

if #out < n then
  local candidates = {}
  local pt = redis.call('ZRANGE', K_OPEN, 0, 7, 'WITHSCORES')
  for i = 1, #pt, 2 do candidates[#candidates + 1] = {1, tonumber(pt[i + 1]), pt[i], false, 0} end
  local pm = redis.call('ZRANGE', K_OPEN_MAPS, 0, 63, 'WITHSCORES')
  for i = 1, #pm, 2 do
    local ref = pm[i]
    local job, name, pass = parse_pass_ref(ref)
    local bk = K_pass_builders(job, name, pass)
    local rank, others = 2, 0
    if held[ref] or redis.call('SISMEMBER', bk, wid) == 1 then rank = 0
    else
      others = other_builders(bk)
      if others == 0 then rank = 1 end
    end
    candidates[#candidates + 1] = {rank, tonumber(pm[i + 1]), ref, true, others}
  end
  table.sort(candidates, function(a, b)
    if a[1] ~= b[1] then return a[1] < b[1] end
    return a[2] < b[2]
  end)
  local live = math.max(1, redis.call('ZCOUNT', K_WORKERS, live_after, '+inf'))
  local shared = false
  for _, c in ipairs(candidates) do
    if #out >= n then break end
    local job, name, pass = parse_pass_ref(c[3])
    if batch_job == nil or job == batch_job then
      if not shared then
        local queued = num(redis.call('HGET', K_job(job), 'tasks_queued'), 0)
        n = math.min(n, #out + math.max(1, math.ceil(queued / live)))
        shared = true
      end
      local want = n - #out
      if c[1] == 2 then want = math.min(want, steal_share(job, name, pass, c[5])) end
      if want > 0 then take(c[3], want, c[4]) end
    end
  end
end

if #out > 0 then redis.call('HINCRBY', wk, 'leases', #out) end
local bell = redis.call('XREVRANGE', K_DOORBELL, '+', '-', 'COUNT', 1)
local last = '0-0'
if bell[1] then last = bell[1][1] end
return {out, last}
"""

# Heartbeat: ARGV[5] caller, [6..12] worker, [13] m, then m x (task id, attempt,
# secret hash). Returns m x {keep (0/1), reason}; a kept lease's deadline moves on.
HEARTBEAT = r"""
local caller = ARGV[5]
local m = tonumber(ARGV[13])
local now, nows, now_ms = clock()
local wk = seen(6, nows, now)
local out = {}
local kept = 0
for i = 0, m - 1 do
  local tid, attempt, h = ARGV[14 + 3 * i], tonumber(ARGV[15 + 3 * i]), ARGV[16 + 3 * i]
  local job = parse_task_id(tid)
  local reason = ''
  if not job then reason = 'lease lost: not a lease id' else reason = job_problem(job) end
  if reason == '' then
    local state, current = check_holder(tid, attempt, h, caller)
    if state == 'done' then reason = 'done: the task was committed'
    elseif state == 'denied' then reason = 'lease lost: not held by this worker'
    elseif state == 'stale' then reason = 'lease lost: attempt ' .. current .. ' is current'
    elseif tonumber(redis.call('ZSCORE', K_LEASES, tid) or '0') == 0 then reason = 'lease lost: handed back'
    else redis.call('ZADD', K_LEASES, 'XX', now_ms + LEASE_MS, tid) end
  end
  if reason == '' then
    kept = kept + 1
    out[#out + 1] = {1, ''}
  else
    out[#out + 1] = {0, reason}
  end
end
redis.call('HSET', wk, 'leases', kept)
return out
"""

# Commit a batch of results, each fenced and counted on its own, in order, as
# separate scripts would (one script: one round trip for a worker's ReportMany).
# ARGV[5] the number of results, then per result 17 + k arguments from `a`:
# [a] caller, [+1] task id, [+2] attempt, [+3] secret hash, [+4] the tile's
# accumulator state the merge was computed from, [+5] new accumulator ('' when the
# result is stored as a delta), [+6] new state, [+7] delta field ('' when merged),
# [+8] delta bytes, [+9] number of merged delta fields k, then k fields; then
# [+10+k] tile error ('-' unchanged, '' unknown, else "terms squares"), [+11+k]
# samples per pixel now (for the tile event), [+12+k] pixel samples, [+13+k]
# render seconds, [+14+k] photon maps built, [+15+k] worker id, [+16+k] tile
# event JSON (without elapsed_s and rel_error). Returns one {status, detail} per
# result: 'ok' with the new passes_done (or -1), 'conflict' (the tile changed
# since it was read: merge again), or why it does not count.
COMMIT = r"""
-- a float's text negated as text, so that taking a share back is exact
local function negated(v)
  if string.sub(v, 1, 1) == '-' then return string.sub(v, 2) end
  return '-' .. v
end

-- ARGV from a (per result): caller, task id, attempt, secret hash, the tile's state the
-- merge started from, the field of its blob (queue/commit.py, staged_commit), the new
-- state, the accumulator field it replaces, 'acc' or 'delta', k and the k delta fields
-- folded in, then `at`: error share, samples, pixel samples, seconds, photon maps
-- built, worker id, tile event, and the blob itself when small ('' when staged).
local function commit_one(a)
  local caller, tid, attempt, h = ARGV[a], ARGV[a + 1], tonumber(ARGV[a + 2]), ARGV[a + 3]
  local job, name, pass, tile = parse_task_id(tid)
  local ak = K_accumulators(job, name)
  local staged = ARGV[a + 5]
  local k = tonumber(ARGV[a + 9])
  local at = a + 10 + k
  local inline = ARGV[at + 7]
  local state, current = check_holder(tid, attempt, h, caller)
  if state ~= 'ok' then
    redis.call('HDEL', ak, staged)
    if state ~= 'denied' then redis.call('HINCRBY', K_METRICS, 'results_stale_dropped', 1) end
    return {state, current}
  end
  local problem = job_problem(job)
  if problem ~= '' then
    redis.call('HDEL', ak, staged)
    redis.call('HINCRBY', K_METRICS, 'results_stale_dropped', 1)
    return {'over', problem}
  end
  -- the tile changed since the merge (another commit of it), or the staged blob was lost
  -- (a Redis restart between the two): merged again by the caller
  if (redis.call('HGET', ak, K_acc_state_field(tile)) or '') ~= ARGV[a + 4]
      or (inline == '' and redis.call('HEXISTS', ak, staged) == 0) then
    redis.call('HDEL', ak, staged)
    return {'conflict', 0}
  end
  if inline ~= '' then redis.call('HSET', ak, staged, inline) end
  local merged = ARGV[a + 8] == 'acc'
  local rk = K_render(job, name)
  local now, nows, now_ms = clock()

  -- the sums: merged in pass order, or kept as a delta until the passes before it are
  -- in; the staged blob is adopted by the new state naming it
  redis.call('HSET', ak, K_acc_state_field(tile), ARGV[a + 6])
  if merged then
    if ARGV[a + 7] ~= '' then redis.call('HDEL', ak, ARGV[a + 7]) end
    for i = 1, k do redis.call('HDEL', ak, ARGV[a + 9 + i]) end
  end

  -- the render's error estimate: replace the tile's share "terms squares" (sums over
  -- its pixels of the relMSE terms and their squares, for the interval)
  local err = ARGV[at]
  if err ~= '-' then
    local ek = K_tile_errors(job, name)
    local old = redis.call('HGET', ek, tile)
    if old and old ~= '' then
      local t, q = string.match(old, '^(%S+) (%S+)$')
      redis.call('HINCRBYFLOAT', rk, 'err_sum', negated(t))
      redis.call('HINCRBYFLOAT', rk, 'err_sq', negated(q))
    else
      redis.call('HINCRBY', rk, 'err_unknown', -1)
    end
    if err == '' then redis.call('HINCRBY', rk, 'err_unknown', 1)
    else
      local t, q = string.match(err, '^(%S+) (%S+)$')
      redis.call('HINCRBYFLOAT', rk, 'err_sum', t)
      redis.call('HINCRBYFLOAT', rk, 'err_sq', q)
    end
    redis.call('HSET', ek, tile, err)
  end

  -- the task is done: its entry acknowledged and deleted, its record forgotten
  local sk = K_pass_stream(job, name, pass)
  redis.call('XACK', sk, GROUP, K_entry_id(tile + 1))
  redis.call('XDEL', sk, K_entry_id(tile + 1))
  forget_task(job, tid)

  -- counters
  local done = redis.call('HINCRBY', rk, K_done_field(pass), 1)
  redis.call('HINCRBY', K_METRICS, 'tasks_done', 1)
  local bucket = K_tiles_rate(math.floor(now / 10))
  redis.call('INCR', bucket)
  redis.call('EXPIRE', bucket, 120)
  local wk = K_worker(ARGV[at + 5])
  if redis.call('EXISTS', wk) == 1 then
    redis.call('HINCRBY', wk, 'tiles_done', 1)
    redis.call('HINCRBY', wk, 'pixel_samples', ARGV[at + 2])
    redis.call('HINCRBYFLOAT', wk, 'render_seconds', ARGV[at + 3])
    if tonumber(redis.call('HGET', wk, 'leases') or '0') > 0 then redis.call('HINCRBY', wk, 'leases', -1) end
  end
  if tonumber(ARGV[at + 4]) > 0 then redis.call('HINCRBY', rk, 'photon_maps_built', ARGV[at + 4]) end
  -- a photon-mapping pass (it has builders while in flight): what its tile took, for build_cost
  if redis.call('EXISTS', K_pass_builders(job, name, pass)) == 1 then
    note_tile_time(rk, tonumber(ARGV[at + 3]), tonumber(ARGV[at + 4]) > 0)
  end

  local r = redis.call('HMGET', rk, 'tiles', 'passes_done', 'started_at', 'err_sum', 'err_unknown', 'pixels', 'err_sq')
  -- the tile event, when the tile's merged sums changed; the estimate and its
  -- interval as queue/estimate.py interval() has them
  if merged then
    local ev = cjson.decode(ARGV[at + 6])
    ev['elapsed_s'] = now - num(r[3], now)
    local n = num(r[6], 0)
    if num(r[5], 1) == 0 and n > 0 then
      local est = math.max(num(r[4], 0), 0) / n
      local var = 0
      if n > 1 then var = math.max(0, (num(r[7], 0) - num(r[4], 0) * est) / (n - 1)) end
      local half = 1.96 * math.sqrt(var / n)
      ev['rel_error'] = math.sqrt(est)
      ev['rel_error_interval'] = {math.sqrt(math.max(0, est - half)), math.sqrt(est + half)}
    else ev['rel_error'] = cjson.null end
    add_event(job, 'tile', cjson.encode(ev))
  end

  -- pass completion: passes_done moves over every complete pass, and a plan is due
  local tiles, passes_done = tonumber(r[1]), tonumber(r[2])
  if done < tiles then return {'ok', -1} end
  drop_pass(job, name, pass)
  if pass ~= passes_done then return {'ok', -1} end
  while tonumber(redis.call('HGET', rk, K_done_field(passes_done)) or '0') >= tiles do
    redis.call('HDEL', rk, K_done_field(passes_done))
    passes_done = passes_done + 1
  end
  redis.call('HSET', rk, 'passes_done', passes_done)
  redis.call('ZADD', K_REPLAN, now_ms, K_render_ref(job, name))
  return {'ok', passes_done}
end

local out, a = {}, 6
for i = 1, tonumber(ARGV[5]) do
  out[i] = commit_one(a)
  a = a + 18 + tonumber(ARGV[a + 9])
end
return out
"""

# Hand a lease back (Release, or a transient Fail that costs a try): ARGV[5] caller,
# [6] task id, [7] attempt, [8] secret hash, [9] '1' for a free release, [10] field,
# [11] message, [12] the counter it adds to (queue/metrics.py COUNTERS). Returns the
# holder check ('ok', 'denied', 'stale', 'done') or 'over'.
HAND_BACK = r"""
local caller, tid, attempt, h = ARGV[5], ARGV[6], tonumber(ARGV[7]), ARGV[8]
local job = parse_task_id(tid)
local state = check_holder(tid, attempt, h, caller)
if state ~= 'ok' then return state end
if job_problem(job) ~= '' then return 'over' end
redis.call('HSET', K_task(tid), 'released', ARGV[9], 'last_field', ARGV[10], 'last_message', ARGV[11])
redis.call('ZADD', K_LEASES, 0, tid)
redis.call('HINCRBY', K_METRICS, ARGV[12], 1)
ring()
return 'ok'
"""

# The renderer rejected a task's input: fail its job. ARGV[5] caller, [6] task id,
# [7] attempt, [8] secret hash, [9] field, [10] message.
FAIL = r"""
local caller, tid, attempt, h = ARGV[5], ARGV[6], tonumber(ARGV[7]), ARGV[8]
local job = parse_task_id(tid)
local state = check_holder(tid, attempt, h, caller)
if state ~= 'ok' then return state end
end_job(job, S.FAILED, ARGV[9], ARGV[10])
return 'ok'
"""

# Does the caller hold this lease now? GetScene and GetBlob name no worker, so the
# holder is matched by its principal (token, and certificate under mTLS) and the
# lease secret. ARGV[5] principal, [6] task id, [7] secret hash. Returns
# {'ok', scene id, blobs JSON} or {why not}.
HOLDS = r"""
local principal, tid, h = ARGV[5], ARGV[6], ARGV[7]
local job = parse_task_id(tid)
local tk = K_task(tid)
local current = redis.call('HGET', tk, 'attempt')
if not current then return {'done'} end
local t = redis.call('HMGET', tk, K_secret_field(current), K_holder_field(current))
if t[1] ~= h or string.sub(t[2] or '', 1, #principal + 1) ~= principal .. '|' then return {'denied'} end
if job_problem(job) ~= '' then return {'over'} end
local f = redis.call('HMGET', K_job(job), 'scene_id', 'blobs')
return {'ok', f[1], f[2] or '[]'}
"""

# Fail or cancel a job: ARGV[5] job, [6] status, [7] field, [8] message. Returns 1, or
# 0 when the job is unknown or already final.
END_JOB = r"""
return end_job(ARGV[5], ARGV[6], ARGV[7], ARGV[8])
"""

# Create a job. ARGV[5] job id, [6] job record JSON, [7] owner, [8] created_at,
# [9] forget listings before this time ('' never), [10] number of blobs b, then b
# shas, then the number of renders and per render: name, record JSON, config
# bytes, passes to queue, '1' if its passes build photon maps. The scene is SET by
# the caller in the same MULTI. Returns 0, or i (1-based) when blob i is missing.
CREATE_JOB = r"""
local job, owner = ARGV[5], ARGV[7]
local b = tonumber(ARGV[10])
local rec = cjson.decode(ARGV[6])
-- what this MULTI stored but no job uses after all must not stay forever
local function unreferenced(refs_key, key)
  if tonumber(redis.call('GET', refs_key) or '0') == 0 and redis.call('TTL', key) == -1 then
    redis.call('EXPIRE', key, UNREFERENCED_TTL)
  end
end
for i = 1, b do
  if redis.call('EXISTS', K_blob(ARGV[10 + i])) == 0 then
    unreferenced(K_scene_refs(rec['scene_id']), K_scene(rec['scene_id']))
    for j = 1, b do unreferenced(K_blob_refs(ARGV[10 + j]), K_blob(ARGV[10 + j])) end
    return i
  end
end
local jk = K_job(job)
for field, value in pairs(rec) do redis.call('HSET', jk, field, value) end
redis.call('INCR', K_scene_refs(rec['scene_id']))
redis.call('PERSIST', K_scene(rec['scene_id']))
local blobs = {}
for i = 1, b do
  local sha = ARGV[10 + i]
  redis.call('INCR', K_blob_refs(sha))
  redis.call('PERSIST', K_blob(sha))
  blobs[#blobs + 1] = sha
end
redis.call('HSET', jk, 'blobs', cjson.encode(blobs), 'tasks_queued', 0, 'renders_done', 0)
redis.call('ZADD', K_JOBS, ARGV[8], job)
redis.call('ZADD', K_jobs_of(owner), ARGV[8], job)
redis.call('SADD', K_active_jobs_of(owner), job)
if ARGV[9] ~= '' then
  redis.call('ZREMRANGEBYSCORE', K_JOBS, 0, ARGV[9])
  redis.call('ZREMRANGEBYSCORE', K_jobs_of(owner), 0, ARGV[9])
end
redis.call('HINCRBY', K_JOB_STATUS_COUNTS, S.QUEUED, 1)
local at = 12 + b
local tiles = tonumber(rec['tiles'])
for _ = 1, tonumber(ARGV[11 + b]) do
  local name = ARGV[at]
  local rk = K_render(job, name)
  for field, value in pairs(cjson.decode(ARGV[at + 1])) do redis.call('HSET', rk, field, value) end
  redis.call('HSET', rk, 'config', ARGV[at + 2], 'planned', 0, 'enqueued', ARGV[at + 3])
  for p = 0, tonumber(ARGV[at + 3]) - 1 do enqueue_pass(job, name, p, tiles, ARGV[at + 4] == '1') end
  at = at + 5
end
add_event(job, 'status')
return 0
"""

# Apply a render's plan once its passes_done moved: ARGV[5] job, [6] render,
# [7] the passes_done it was made for, [8] queue passes up to this, [9] the time
# budget's final sample count ('' none), [10] '1' if the render is done, [11] its
# error estimate ('' unknown), [12] samples per pixel after passes_done, [13] '1'
# if its passes build photon maps, [14] [15] a time budget's tail_from and tail_cap
# ('' none; like the final count, set once). Returns 1, or 0 when passes_done moved
# on (or the plan was applied already): plan again.
APPLY_PLAN = r"""
local job, name, expected = ARGV[5], ARGV[6], tonumber(ARGV[7])
local rk = K_render(job, name)
local f = redis.call('HMGET', rk, 'passes_done', 'planned', 'enqueued', 'started_at', 'total_units', 'tail_from')
if num(f[1], 0) ~= expected or num(f[2], -1) == expected then return 0 end
local ref = K_render_ref(job, name)
if job_problem(job) ~= '' then
  redis.call('ZREM', K_REPLAN, ref)
  return 1
end
local now, nows = clock()
local elapsed = now - num(f[4], now)
local rel = cjson.null
if ARGV[11] ~= '' then rel = tonumber(ARGV[11]) end
redis.call('RPUSH', K_history(job, name),
           cjson.encode({elapsed_s = elapsed, rel_error = rel, samples = tonumber(ARGV[12])}))
if ARGV[9] ~= '' and not f[5] then redis.call('HSET', rk, 'total_units', ARGV[9]) end
if ARGV[14] ~= '' and not f[6] then redis.call('HSET', rk, 'tail_from', ARGV[14], 'tail_cap', ARGV[15]) end
local tiles = tonumber(redis.call('HGET', K_job(job), 'tiles'))
local enqueued = num(f[3], 0)
for p = enqueued, tonumber(ARGV[8]) - 1 do enqueue_pass(job, name, p, tiles, ARGV[13] == '1') end
if tonumber(ARGV[8]) > enqueued then redis.call('HSET', rk, 'enqueued', ARGV[8]) end
redis.call('HSET', rk, 'planned', expected)
redis.call('ZREM', K_REPLAN, ref)
add_event(job, 'status')
if ARGV[10] == '1' then
  redis.call('HSET', rk, 'status', S.DONE, 'finished_at', nows, 'achieved_time_s', string.format('%.6f', elapsed),
             'achieved_rel_error', ARGV[11])
  local renders = cjson.decode(redis.call('HGET', K_job(job), 'renders'))
  if redis.call('HINCRBY', K_job(job), 'renders_done', 1) == #renders then end_job(job, S.DONE, '', '') end
end
return 1
"""

# Store an uploaded blob: a new one expires after UNREFERENCED_TTL unless a job
# takes it; one that exists keeps its lifetime (only extended). ARGV[5] sha, [6] content.
STORE_BLOB = r"""
local k = K_blob(ARGV[5])
if redis.call('EXISTS', k) == 1 then
  if redis.call('TTL', k) >= 0 then redis.call('EXPIRE', k, UNREFERENCED_TTL, 'GT') end
  return 0
end
redis.call('SET', k, ARGV[6], 'EX', UNREFERENCED_TTL)
return 1
"""


def status_constants() -> str:
    """JobStatus in Lua: S.QUEUED ... and the FINAL set, so no script spells a status."""
    names = ", ".join(f"{st.name} = '{st.value}'" for st in JobStatus)
    final = ", ".join(f"['{st.value}'] = true" for st in FINAL)
    return f"local S = {{{names}}}\nlocal FINAL = {{{final}}}\n"


def common_args(s: Settings) -> list:
    return [s.job_retention_s, int(s.lease_timeout_s * 1000), s.max_tries, s.blob_unreferenced_ttl_s]


class Script:
    """One Lua script with the prelude, run by EVALSHA (loaded again after NOSCRIPT,
    e.g. when Redis restarted)."""

    def __init__(self, body: str):
        constants = (f"local EVENTS_MAXLEN = {EVENTS_MAXLEN}\nlocal FORGET_WORKER_S = {FORGET_WORKER_S}\n"
                     f"local KEEP_SECRETS = {KEEP_SECRETS}\n" + status_constants())
        self.source = keys.lua_prelude() + constants + LIBRARY + body
        self.sha = hashlib.sha1(self.source.encode()).hexdigest()

    async def __call__(self, r: Redis, s: Settings, *args):
        argv = common_args(s) + list(args)
        try:
            return await r.evalsha(self.sha, 0, *argv)
        except NoScriptError:
            return await r.eval(self.source, 0, *argv)

    def queue_by_sha(self, pipe, s: Settings, *args) -> None:
        """Queue it by EVALSHA on a pipeline that is not a transaction: its NoScriptError
        comes back as the command's reply, for the caller to run it again by __call__."""
        pipe.evalsha(self.sha, 0, *common_args(s), *args)

    def queue(self, pipe, s: Settings, *args) -> None:
        """Queue it on a pipeline (EVAL: a MULTI cannot recover from NOSCRIPT)."""
        pipe.eval(self.source, 0, *common_args(s), *args)


lease = Script(LEASE)
heartbeat = Script(HEARTBEAT)
commit = Script(COMMIT)
hand_back = Script(HAND_BACK)
fail = Script(FAIL)
holds = Script(HOLDS)
end_job = Script(END_JOB)
create_job = Script(CREATE_JOB)
apply_plan = Script(APPLY_PLAN)
store_blob = Script(STORE_BLOB)
