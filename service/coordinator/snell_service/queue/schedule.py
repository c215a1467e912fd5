"""The pass schedule and the decision of how many passes to queue: pure functions.

A render is cut into passes, and every tile of pass k is queued before any tile
of pass k+1, so the whole image sharpens together. A path-tracing pass renders
sample indices [first, first + count) of every pixel of a tile: the first pass is
1 spp, so the first tile shows within about a second, and sizes double up to a
cap chosen so that one task is `task_paths` camera paths, which keeps the
per-task queue overhead (lease, report, merge: a few ms) a few percent of its
render time. A photon-mapping pass is one progressive pass (first = pass, count = 1).
A time budget's passes are also capped in time (the tail, _plan_time). A fixed
budget's last pass takes in a remainder under half the pass before it rather than
leave it a pass of its own: 64 spp are 1, 2, 4, 8, 16, 33, not ..., 16, 32, 1, whose
last pass would be a task per tile for 1/64 of the samples (a power-of-two budget,
the usual kind, always left one), each costing the queue what a full one does.
"""
from dataclasses import dataclass, replace
import math

import snell_renderer  # the renderer's module (make build)

from ..core.integrators import UNITS, info

FIXED = UNITS  # budgets in an integrator's unit (scene.proto), vs open-ended ones
OPEN = ("time_budget_s", "target_rel_error")


def pass_cap(integrator: str, tile_area: int, task_paths: int) -> int:
    """Largest pass in sample units: 1 for a pass-major integrator (a pass is one unit),
    else the power of two nearest task_paths / tile_area."""
    if info(integrator).pass_major:
        return 1
    per_pixel = max(1, task_paths // max(1, tile_area))
    return 1 << (per_pixel.bit_length() - 1)


@dataclass(frozen=True)
class Schedule:
    """Pass k covers sample units [first(k), first(k) + count(k)); `total` truncates the last.
    From pass tail_from on, passes are tail_cap units (a time budget's tail, _plan_time)."""
    cap: int  # a power of two
    total: int | None = None  # sample units asked for (spp or passes), None when open-ended
    tail_from: int | None = None
    tail_cap: int | None = None
    # `total` was known before any pass was queued (a fixed budget), so its last pass may
    # take in a small remainder. Not once a time budget or target decides it: the pass
    # before the remainder has been queued (or rendered) with its bounds by then.
    fixed: bool = False

    @classmethod
    def of(cls, cap: int, budget_kind: str, budget_value: float, total_units: int | None,
           tail_from: int | None, tail_cap: int | None) -> "Schedule":
        """A render's schedule from its stored fields (records.Render and the lease script's row)."""
        fixed = budget_kind in FIXED
        total = int(budget_value) if fixed else total_units
        return cls(cap, total, tail_from, tail_cap, fixed)

    def _doubling_first(self, k: int) -> int:
        m = self.cap.bit_length() - 1  # passes 0..m double: 1, 2, ..., cap
        return (1 << k) - 1 if k <= m else (1 << m) - 1 + (k - m) * self.cap

    def _unbounded_first(self, k: int) -> int:
        if self.tail_from is None or k <= self.tail_from:
            return self._doubling_first(k)
        return self._doubling_first(self.tail_from) + (k - self.tail_from) * self.tail_cap

    def _passes_to(self, units: int) -> int:
        """The fewest passes whose unbounded schedule covers `units` (closed form: a budget
        of 2^20 spp at a cap of 32 is 32768 passes, and this runs on every commit)."""
        if units <= 0:
            return 0
        m = self.cap.bit_length() - 1
        k = units.bit_length() if units < (1 << m) else m + -(-(units - ((1 << m) - 1)) // self.cap)
        if self.tail_from is not None and k > self.tail_from:
            k = self.tail_from + -(-(units - self._doubling_first(self.tail_from)) // self.tail_cap)
        return k

    def _joins_last(self, k: int) -> bool:
        """Whether pass k is a fixed budget's remainder under half the pass before it, which
        that pass takes in (see the module's docstring)."""
        if not self.fixed or self.total is None or k < 1:
            return False
        f = self._unbounded_first(k)
        if not f < self.total <= self._unbounded_first(k + 1):
            return False
        return 2 * (self.total - f) < f - self._unbounded_first(k - 1)

    def first(self, k: int) -> int:
        f = self._unbounded_first(k)
        if self.total is None:
            return f
        return self.total if f >= self.total or self._joins_last(k) else f

    def count(self, k: int) -> int:
        return self.first(k + 1) - self.first(k)

    def units_after(self, passes: int) -> int:
        """Sample units per pixel once passes 0..passes-1 are done."""
        return self.first(passes)

    def passes(self) -> int | None:
        """How many passes a fixed budget takes (None when open-ended)."""
        if self.total is None:
            return None
        k = self._passes_to(self.total)
        return k - 1 if self._joins_last(k - 1) else k


@dataclass(frozen=True)
class Progress:
    passes_done: int         # passes complete from pass 0 on without a gap
    enqueued: int            # passes queued so far (0..enqueued-1)
    elapsed_s: float         # since the job was accepted: a time budget's clock (progress.advance)
    rel_error: float | None  # estimate after passes_done passes; None while unknown
    rate: float | None = None  # sample units per second over the recent passes (progress.recent_rate)


@dataclass(frozen=True)
class Plan:
    enqueue_until: int  # queue passes enqueued..enqueue_until-1
    finished: bool      # no pass in flight and none wanted: the render is done
    total: int | None = None  # a time budget's final sample count, once decided (truncates the last pass)
    tail: tuple[int, int] | None = None  # a time budget's (tail_from, tail_cap), once decided


# A target error is trusted only after an integrator's min_units_for_target
# (scene.proto): with fewer, the sample variance of a pixel whose rare paths
# (caustics) have not shown up yet is too small, and a render would stop early.


def plan(kind: str, value: float, sched: Schedule, p: Progress, window: int, max_units: int,
         min_units: int = 1) -> Plan:
    """How many passes should be queued, and whether the render is done.

    Called when a render is created and whenever its passes_done grows. At most
    `window` passes are in flight. Fixed budgets queue every pass. A time budget
    (counted from the job's acceptance, as the CLI counts from its start) queues
    passes that end within the budget at the recent passes' rate, ahead of the pass
    in flight only with AHEAD_SLACK to spare; the first that would not end in time
    waits until nothing is in flight, and is then cut to the samples that fit
    (`total`), after which it is a fixed budget. Deciding the last pass from the
    clock and rate just measured is what holds the end to the budget: decided a
    pass ahead, from a rate measured over the small early passes (their per-pass
    costs weigh more), the job ended 16-22% early. Passes are capped in time
    (PASS_SHARE), so a change of the machine's speed during the last pass moves
    the end by a small share of the budget. A target error queues a pass only while the samples before it fall
    short of n * (e / target)^2 (error ~ 1/sqrt(n)), so it overshoots by at most
    one pass; the target counts as met from min_units on.
    """
    limit = p.passes_done + window
    if kind in FIXED or sched.total is not None:
        until = max(p.enqueued, min(limit, sched.passes()))
        return Plan(until, p.passes_done >= sched.passes())
    if kind == "time_budget_s":
        return _plan_time(value, sched, p, limit, max_units)
    until = p.enqueued
    reached = _target_reached(value, sched, p, min_units)
    while until < limit and sched.first(until) < max_units and not reached \
            and _target_wants(value, sched, p, until, min_units):
        until += 1
    if until == p.passes_done and not reached and sched.first(until) < max_units:
        until += 1  # nothing in flight and the estimate says not yet, whatever the prediction said
    return Plan(until, until == p.passes_done, _target_total(value, sched, p, until, min_units))


def _target_total(target: float, sched: Schedule, p: Progress, until: int, min_units: int) -> int | None:
    """Where a target render should end if the pass just queued (until - 1) overshoots the
    samples the target needs: passes double, so stopping only at pass ends would overshoot
    by up to 2x (measured relMSE down to ~0.4 t^2 under QMC). The prediction takes the
    error as 1/sqrt(n), pessimistic under QMC, so the render ends at or under the target;
    only a pass not queued before may be cut (tasks of queued passes may be leased), so
    the cut is decided from the estimate a pass before it is trusted to stop the render
    (passes in flight would have taken the pass past the point otherwise: measured 0.5 t^2
    on the Cornell box), but never below min_units."""
    k = until - 1
    done_units = sched.units_after(p.passes_done)
    # From half of min_units on: passes double, so the pass queued then is the one that
    # crosses min_units (from 7 spp the estimate cut the Cornell box at 18 spp: 2.8 t^2).
    if k < p.enqueued or k < 0 or 2 * done_units < min_units or p.rel_error is None \
            or not math.isfinite(p.rel_error) or p.rel_error <= target:
        return None
    needed = max(math.ceil(done_units * (p.rel_error / target) ** 2), min_units)
    return needed if sched.first(k) < needed < sched.first(k + 1) else None


# A time budget's prediction of when a pass queued now ends may be off by this
# fraction of how far ahead it looks: the rate of one pass differs from the next
# by ~10%, at times 20-30%, on a shared 2-core machine (tests/service/
# test_budget.py prints the passes' rates). A pass is queued ahead of the one in
# flight only if it ends in time even 10% late; the one that would not waits, so
# that the last pass is decided on the clock and rate measured when it starts.
AHEAD_SLACK = 0.1

# A time budget's passes take at most this share of the budget (at the rate the
# tail is decided with): the tail. A change of the machine's speed during the
# last pass moves the end by the rate's error times that pass's length. With
# doubling passes the last was up to half the budget, and underwater's last pass,
# at 60 spp/s after 80 (a quiet machine), ended the job 11% late. Passes of 1/16
# leave the last at most about 1/16 + AHEAD_SLACK of the look-ahead, so a 25%
# swing moves the end by ~2%. What smaller passes cost: a plan each (a few ms of
# coordinator time, off the workers' path while passes are queued ahead), and the
# last one waits for the pipeline to drain, as it did before.
PASS_SHARE = 1 / 16


def _plan_time(budget: float, sched: Schedule, p: Progress, limit: int, max_units: int) -> Plan:
    if p.passes_done == 0:  # nothing measured yet: fill the window
        return Plan(max(p.enqueued, limit), False)
    done_units = sched.units_after(p.passes_done)
    # Sample units per second: the recent passes' (progress.recent_rate) when
    # known, else over the whole render, start-up included (pessimistic).
    rate = p.rate if p.rate else done_units / max(p.elapsed_s, 1e-6)
    sched = _with_tail(budget, sched, p)
    tail = None if sched.tail_from is None else (sched.tail_from, sched.tail_cap)

    def end_of(k: int) -> float:
        """When pass k would end, passes in flight first, at `rate` from now."""
        return p.elapsed_s + (sched.first(k + 1) - done_units) / rate

    until = p.enqueued
    while until < limit and sched.first(until) < max_units:
        if until > p.passes_done:  # a pass is in flight: queue `until` behind it only if it surely ends in time
            if p.elapsed_s + (end_of(until) - p.elapsed_s) * (1 + AHEAD_SLACK) <= budget:
                until += 1
                continue
            # else wait: when nothing is in flight, the last pass is cut from a fresh clock and rate
            return Plan(until, False, tail=tail)
        if end_of(until) <= budget:
            until += 1
            continue
        fits = units_that_fit(budget - p.elapsed_s, rate)
        if fits >= 1:  # cut it to what fits: it is the last pass
            return Plan(until + 1, False, sched.first(until) + fits, tail)
        return Plan(until, True, sched.first(until), tail)  # the passes done are the last
    return Plan(until, until == p.passes_done, tail=tail)


def _with_tail(budget: float, sched: Schedule, p: Progress) -> Schedule:
    """The schedule with its tail (PASS_SHARE), decided once: from the first pass not yet
    queued that would take longer than PASS_SHARE of the budget, passes are what that
    share renders at the recent passes' rate. Only once that rate is known (progress.
    recent_rate, from the second pass on): the rate over the start-up is far too low,
    and would make passes of a unit or two. Queued passes keep their bounds."""
    if sched.tail_from is not None or not p.rate:
        return sched
    units = max(1, int(p.rate * PASS_SHARE * budget))
    if sched.cap <= units:
        return sched  # no pass takes longer (counts grow to the cap): no tail yet
    k = p.enqueued
    while sched.count(k) <= units:
        k += 1
    return replace(sched, tail_from=k, tail_cap=units)


def units_that_fit(seconds_left: float, rate: float) -> int:
    """The last pass of a time budget: the units that fit in the time left at `rate`
    (units per second), to the nearest, by the renderer's rule, which is the CLI's
    last round too (renderer/include/snell/render.h units_that_fit)."""
    return snell_renderer.units_that_fit(seconds_left, 1 / rate) if rate > 0 else 0


def _target_reached(target: float, sched: Schedule, p: Progress, min_units: int) -> bool:
    return p.rel_error is not None and p.rel_error <= target and sched.units_after(p.passes_done) >= min_units


def _target_wants(target: float, sched: Schedule, p: Progress, k: int, min_units: int) -> bool:
    """Whether pass k is worth queueing given the estimate after passes 0..passes_done-1."""
    done_units = sched.units_after(p.passes_done)
    if p.passes_done == 0 or done_units == 0 or p.rel_error is None or not math.isfinite(p.rel_error):
        return True  # nothing measured yet
    needed = max(done_units * (p.rel_error / target) ** 2, min_units)
    return sched.first(k) < needed
