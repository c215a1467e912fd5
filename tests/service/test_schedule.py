"""The pass schedule and the queueing plan are pure functions: checked here without Redis."""
import pytest

from snell_service.queue.schedule import AHEAD_SLACK, Plan, Progress, Schedule, pass_cap, plan, units_that_fit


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
    cut = plan("time_budget_s", 2.5, s, Progress(4, 4, 2.0, None, rate=8.0), 2, 1 << 30)
    assert cut == Plan(5, False, 19)
    # from then on it is a fixed budget of 19 spp
    fixed = Schedule(cap=1 << 20, total=cut.total)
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
    assert plan("time_budget_s", 4.44, s, Progress(4, 4, 1.0 + 8 / 7, None, rate=7.0), 2, 1 << 30).enqueue_until == 5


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
