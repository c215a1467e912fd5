"""The pass schedule and the queueing plan are pure functions: checked here without Redis."""
from dataclasses import replace

import pytest

from snell_service.queue import schedule
from snell_service.queue.schedule import (AHEAD_SLACK, PASS_SHARE, Plan, Progress, Schedule, pass_cap, plan,
                                          units_that_fit)


def test_pt_passes_start_at_one_sample_and_double_up_to_the_cap():
    s = Schedule(cap=8)
    assert [s.count(k) for k in range(7)] == [1, 2, 4, 8, 8, 8, 8]
    assert [s.first(k) for k in range(5)] == [0, 1, 3, 7, 15]


def test_passes_tile_the_sample_range_without_gap_or_overlap():
    for cap in (1, 2, 16, 128):
        for total in (1, 2, 3, 7, 100, 1000):
            s = Schedule(cap, total)
            ranges = [(s.first(k), s.count(k)) for k in range(s.passes())]
            assert ranges[0][0] == 0 and all(c >= 1 for _, c in ranges)
            assert all(f + c == nf for (f, c), (nf, _) in zip(ranges, ranges[1:]))
            assert ranges[-1][0] + ranges[-1][1] == total == s.units_after(s.passes())


def test_pm_pass_k_is_photon_pass_k():
    s = Schedule(cap=pass_cap("pm", 32 * 32, 1 << 17), total=5)
    assert [(s.first(k), s.count(k)) for k in range(s.passes())] == [(k, 1) for k in range(5)]


@pytest.mark.parametrize("tile_area, cap", [(32 * 32, 128), (64 * 64, 32), (16 * 16, 512), (1000 * 1000, 1)])
def test_pt_cap_keeps_a_task_near_task_paths(tile_area, cap):
    assert pass_cap("pt", tile_area, 1 << 17) == cap


def test_fixed_budget_keeps_the_window_full_until_the_last_pass():
    s = Schedule(cap=4, total=20)  # passes: 1 2 4 4 4 4 1
    assert s.passes() == 7
    assert plan("spp", 20, s, Progress(0, 0, 0, None), 2, 1 << 20).enqueue_until == 2
    assert plan("spp", 20, s, Progress(3, 4, 1, None), 2, 1 << 20).enqueue_until == 5
    last = plan("spp", 20, s, Progress(6, 7, 1, None), 2, 1 << 20)
    assert last.enqueue_until == 7 and not last.finished
    assert plan("spp", 20, s, Progress(7, 7, 1, None), 2, 1 << 20).finished


def test_target_error_stops_queueing_when_the_prediction_is_met():
    s = Schedule(cap=128)
    # after pass 1 (3 spp) the error is 0.3: 0.05 needs about 3 * 36 = 108 spp
    p = plan("target_rel_error", 0.05, s, Progress(2, 2, 1.0, 0.3), 2, 1 << 20)
    assert p.enqueue_until == 4 and not p.finished
    # pass 6 starts at 63 < 108, pass 7 at 127 >= 108: not queued
    p = plan("target_rel_error", 0.05, s, Progress(6, 7, 5.0, 0.3 * (3 / 63) ** 0.5), 2, 1 << 20)
    assert p.enqueue_until == 7
    # reached: nothing more, and done once nothing is in flight
    assert plan("target_rel_error", 0.05, s, Progress(7, 7, 6.0, 0.049), 2, 1 << 20).finished


def test_target_error_keeps_going_while_the_estimate_is_unknown_or_above():
    s = Schedule(cap=128)
    assert plan("target_rel_error", 0.05, s, Progress(1, 2, 0.1, None), 2, 1 << 20).enqueue_until == 3
    # prediction said enough, but the estimate is still above: one more pass
    p = plan("target_rel_error", 0.05, s, Progress(7, 7, 6.0, 0.051), 2, 1 << 20)
    assert p.enqueue_until == 8 and not p.finished


def test_open_budgets_stop_at_the_sample_limit():
    s = Schedule(cap=4)
    p = plan("target_rel_error", 1e-9, s, Progress(5, 5, 1.0, 0.5), 2, s.first(5))
    assert p.finished


def test_time_budget_queues_passes_that_end_in_time_and_cuts_the_first_that_would_not():
    s = Schedule(cap=1 << 20)
    # 7 spp done in 1 s (7 spp/s): passes 3 (8 spp) and 4 (16 spp) end at 1 + 24/7 s
    assert plan("time_budget_s", 10, s, Progress(3, 4, 1.0, None), 2, 1 << 30) == Plan(5, False, None)
    # with 2.5 s, pass 4 would not end in time: it waits for pass 3 (in flight) to end
    assert plan("time_budget_s", 2.5, s, Progress(3, 4, 1.0, None), 2, 1 << 30) == Plan(4, False, None)
    # pass 3 ended at 2 s, at 8 spp/s: pass 4 gets the 0.5 s left, 4 spp, and is the last
    # (its tail, decided before, left pass 4 at 16 spp)
    tailed = Schedule(cap=1 << 20, tail_from=4, tail_cap=16)
    cut = plan("time_budget_s", 2.5, tailed, Progress(4, 4, 2.0, None, rate=8.0), 2, 1 << 30)
    assert cut == Plan(5, False, 19, (4, 16))
    # from then on it is a fixed budget of 19 spp
    fixed = Schedule(cap=1 << 20, total=cut.total, tail_from=4, tail_cap=16)
    assert fixed.count(4) == 4 and fixed.passes() == 5
    assert plan("time_budget_s", 2.5, fixed, Progress(5, 5, 2.5, None), 2, 1 << 30).finished


def test_time_budget_queues_a_pass_ahead_only_with_slack():
    """Pass 4 ends at 1 + 24/7 = 4.43 s at the rate measured; queued behind pass 3 (in
    flight) only if it would end in time with the prediction AHEAD_SLACK longer: 4.77 s."""
    s = Schedule(cap=1 << 20)
    ahead = 1 + 24 / 7 * (1 + AHEAD_SLACK)
    assert plan("time_budget_s", ahead + 0.01, s, Progress(3, 4, 1.0, None), 2, 1 << 30).enqueue_until == 5
    assert plan("time_budget_s", ahead - 0.01, s, Progress(3, 4, 1.0, None), 2, 1 << 30) == Plan(4, False, None)
    # with nothing in flight, a pass that ends in time is queued whole, without slack
    tailed = Schedule(cap=1 << 20, tail_from=4, tail_cap=16)
    assert plan("time_budget_s", 4.44, tailed, Progress(4, 4, 1.0 + 8 / 7, None, rate=7.0), 2,
                1 << 30).enqueue_until == 5


def test_a_time_budgets_passes_are_capped_at_a_share_of_it():
    """At 100 spp/s and 16 s, a pass is at most PASS_SHARE * 16 s * 100 spp/s = 100 spp:
    from the first pass not queued that would be longer (pass 7, 128 spp), passes are 100."""
    p = plan("time_budget_s", 16.0, Schedule(cap=1 << 20), Progress(7, 7, 1.5, None, rate=100.0), 2, 1 << 30)
    assert p.tail == (7, int(100 * PASS_SHARE * 16)) == (7, 100)
    tailed = Schedule(cap=1 << 20, tail_from=7, tail_cap=100)
    assert [tailed.count(k) for k in range(5, 10)] == [32, 64, 100, 100, 100]
    assert tailed.first(8) == 127 + 100
    # passes already queued keep their bounds: the tail starts at the first not queued
    assert plan("time_budget_s", 16.0, Schedule(cap=1 << 20), Progress(6, 8, 1.0, None, rate=100.0), 2,
                1 << 30).tail == (8, 100)


def test_a_time_budgets_tail_waits_for_a_measured_rate_and_is_decided_once():
    """No tail from the start-up's rate (rate None: the first pass carried the scene's
    fetch and build), and once decided it stays, whatever the rate does later."""
    assert plan("time_budget_s", 16.0, Schedule(cap=1 << 20), Progress(1, 2, 1.0, None), 2, 1 << 30).tail is None
    tailed = Schedule(cap=1 << 20, tail_from=7, tail_cap=100)
    assert plan("time_budget_s", 16.0, tailed, Progress(8, 8, 2.5, None, rate=400.0), 2, 1 << 30).tail == (7, 100)
    # a cap below the share: no pass is ever longer, no tail
    assert plan("time_budget_s", 16.0, Schedule(cap=64), Progress(7, 7, 1.5, None, rate=100.0), 2,
                1 << 30).tail is None


def render_by_the_plan(budget: float, rate_at, window: int = 2) -> float:
    """When a time-budget render ends if its passes are rendered one after another at
    rate_at(t) spp/s, planned as the coordinator plans them after each pass (the
    rate: the last pass's), with what the plan decides stored as Redis would."""
    s, t, done, rate = Schedule(cap=1 << 20), 0.0, 0, None
    enqueued = plan("time_budget_s", budget, s, Progress(0, 0, 0.0, None), window, 1 << 30).enqueue_until
    for _ in range(10_000):
        start, units = t, s.count(done)
        while units > 1e-9:  # integrate the rate, piecewise constant over 1 ms steps
            step = min(units, rate_at(t) * 1e-3)
            units, t = units - step, t + step / rate_at(t)
        rate, done = s.count(done) / (t - start), done + 1
        p = plan("time_budget_s", budget, s, Progress(done, enqueued, t, None, rate=rate), window, 1 << 30)
        if p.tail and s.tail_from is None:
            s = replace(s, tail_from=p.tail[0], tail_cap=p.tail[1])
        if p.total is not None and s.total is None:
            s = replace(s, total=p.total)
        enqueued = max(enqueued, p.enqueue_until)
        if p.finished:
            return t
        assert enqueued > done, "the plan left nothing in flight and did not finish"
    raise AssertionError("the render did not end")


@pytest.mark.parametrize("slow_from", [3.0, 3.5, 4.5])
def test_a_slowdown_in_the_last_pass_moves_the_end_by_less_than_five_percent(monkeypatch, slow_from):
    """Underwater in test_budget.py: 80 spp/s, then 60 (-25%) in the last pass. With
    doubling passes (PASS_SHARE = 1: no tail before the end) the last pass, up to half the
    budget, was planned at 80 and ran at 60: 6 s became 6.5-6.8 s. Capped at PASS_SHARE
    of the budget, the last pass is planned at the slower rate (the passes before it ran
    at it) and the end moves by what is left of one short pass."""
    def rate_at(t):
        return 80.0 if t < slow_from else 60.0
    capped = render_by_the_plan(6.0, rate_at)
    assert 0.95 * 6.0 <= capped <= 1.05 * 6.0, capped
    monkeypatch.setattr(schedule, "PASS_SHARE", 1.0)
    doubling = render_by_the_plan(6.0, rate_at)
    assert doubling > 1.05 * 6.0, doubling


def test_the_last_units_are_rounded_to_the_nearest():
    """The renderer's rule (render.h), the CLI's last round's too: 1.75 -> 2, 1.25 -> 1, 0.45 -> 0."""
    assert units_that_fit(0.5, 8.0) == 4 and units_that_fit(0.35, 5.0) == 2 and units_that_fit(0.25, 5.0) == 1
    assert units_that_fit(0.09, 5.0) == 0 and units_that_fit(-1.0, 5.0) == 0 and units_that_fit(1.0, 0.0) == 0


def test_time_budget_ends_when_nothing_more_fits():
    s = Schedule(cap=1 << 20)
    p = plan("time_budget_s", 2.0, s, Progress(4, 4, 2.1, None), 2, 1 << 30)
    assert p.finished and p.total == 15


def test_a_target_met_too_early_is_not_trusted():
    s = Schedule(cap=128)
    # after 7 spp the estimate already says 0.05, but 16 spp are needed to believe it
    early = plan("target_rel_error", 0.1, s, Progress(3, 4, 1.0, 0.05), 2, 1 << 20, min_units=16)
    assert early.enqueue_until == 5 and not early.finished  # pass 4 (15 to 31 spp) still wanted
    assert plan("target_rel_error", 0.1, s, Progress(5, 5, 2.0, 0.05), 2, 1 << 20, min_units=16).finished


def test_a_fixed_budgets_small_remainder_joins_the_pass_before_it():
    """A power-of-two budget would end in a pass of one sample (1, 2, ..., 32, 1): a task
    per tile for 1/64 of the work. A remainder under half the pass before it joins that
    pass; half or more stays a pass of its own."""
    counts = lambda s: [s.count(k) for k in range(s.passes())]  # noqa: E731
    assert counts(Schedule.of(32, "spp", 64, None, None, None)) == [1, 2, 4, 8, 16, 33]
    assert counts(Schedule.of(32, "spp", 1024, None, None, None))[-2:] == [32, 33]
    assert counts(Schedule.of(32, "spp", 79, None, None, None)) == [1, 2, 4, 8, 16, 32, 16]  # exactly half
    assert counts(Schedule.of(32, "spp", 100, None, None, None)) == [1, 2, 4, 8, 16, 32, 37]
    assert counts(Schedule.of(8, "spp", 4, None, None, None)) == [1, 2, 1]
    # A total a time budget decided: the pass before the remainder was queued with its bounds.
    assert counts(Schedule.of(32, "time_budget_s", 10.0, 64, None, None)) == [1, 2, 4, 8, 16, 32, 1]
    assert counts(Schedule.of(1, "passes", 6, None, None, None)) == [1] * 6  # photon passes are passes


@pytest.mark.parametrize("fixed", [False, True])
def test_the_pass_count_in_closed_form_is_the_schedules(fixed):
    """passes() is closed-form (it runs on every commit, and a 2^20-spp budget at a cap of
    32 has 32768 passes); it must be the first pass that reaches the total, tails included."""
    for cap in (1, 2, 8, 32, 512):
        for tail_from, tail_cap in ((None, None), (3, 5), (6, 1), (0, 7)):
            for total in range(1, 1200):
                s = Schedule(cap, total, tail_from, tail_cap, fixed)
                k = 0
                while s.first(k) < total:
                    k += 1
                assert s.passes() == k, (cap, tail_from, tail_cap, total)
