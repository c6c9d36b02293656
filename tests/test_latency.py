"""Latency statistics in fake time."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.latency import ClockOffset, Histogram, Jitter, LinkMonitor, SequenceTracker, Window, percentiles, quantile
from common.rate import Rate


def test_window_percentiles_forget_old_values():
    w = Window(window_s=1.0)
    for k in range(100):
        w.add(k * 0.01, float(k))
    s = w.summary(0.99)
    assert s["n"] == 100 and s["p50"] == pytest.approx(49.5) and s["max"] == 99.0
    assert w.summary(1.5)["n"] == 50  # values older than 1 s are gone


@settings(max_examples=400, deadline=None)
@given(st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=1, max_size=300))
def test_percentiles_are_numpys_linear_percentiles(values):
    """The partial sort gives np.percentile's figures exactly (after the rounding to 4 places)."""
    import numpy as np

    p50, p95, p99 = np.percentile(np.array(values), [50, 95, 99])
    assert percentiles(values) == {"n": len(values), "p50": round(float(p50), 4), "p95": round(float(p95), 4),
                                   "p99": round(float(p99), 4), "max": round(max(values), 4)}
    assert percentiles([]) == {"n": 0}


@settings(max_examples=400, deadline=None)
@given(st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=1, max_size=300),
       st.floats(0.0, 1.0))
def test_quantile_is_numpys_linear_quantile(values, q):
    import numpy as np

    assert quantile(values, q) == float(np.quantile(np.array(values), q))


def test_sequence_tracker_loss_reorder_duplicates():
    t = SequenceTracker()
    assert [t.accept(s) for s in (1, 2, 4, 3, 4, 7)] == [True, True, True, False, False, True]
    assert (t.received, t.reordered, t.duplicates, t.lost) == (5, 1, 1, 2)  # 5 and 6 never came


def test_sequence_tracker_counts_loss_over_its_whole_life():
    t = SequenceTracker(memory=8)
    for seq in (*range(1, 10), *range(11, 5000)):  # 10 lost, then far more than the memory holds
        t.accept(seq)
    assert t.lost == 1 and t.summary()["lost"] == 1


def test_clock_offset_takes_the_minimum_rtt_sample():
    c = ClockOffset()
    # remote clock = local + 100 s; symmetric 1 ms path, then an asymmetric slow sample
    c.add(0.000, 100.001, 100.002, 0.003)
    rtt, _ = c.add(1.000, 101.004, 101.005, 1.007)
    assert rtt == pytest.approx(0.006)
    assert c.offset_s == pytest.approx(100.0)


def test_link_monitor_rtt_subtracts_the_hold_time():
    m = LinkMonitor()
    # sent at 10.000, arrived remotely at 500.0004 (remote clock), held 3 ms, back at 10.0038
    m.on_command(7, 10.000)
    assert m.on_state(10.0038, 7, 10.000, 500.0004, 500.0034, True, ((7, 0.003),)) == [pytest.approx(0.8)]
    assert m.last_rtt_ms == pytest.approx(0.8)
    # a restarted master of the same id: the slave still echoes the old run's command 900, which
    # acknowledges none of this run's
    fresh = LinkMonitor()
    fresh.on_command(1, 20.0)
    assert fresh.on_state(20.002, 900, 9.5, 499.5, 510.0, True, ((900, 10.5),)) == [] and fresh.last_rtt_ms == -1.0
    assert fresh.on_state(20.006, 1, 20.0, 510.0022, 510.0032, True, ((1, 0.001),)) == [pytest.approx(5.0)]
    s = m.summary(10.0038)
    assert s["rtt_ms"]["p50"] == pytest.approx(0.8)
    assert s["one_way_ms"]["up"]["p50"] == pytest.approx(0.4) and "symmetric" in s["one_way_ms"]["assumption"]



def test_link_monitor_measures_every_command_with_its_own_hold():
    """The master sends every 4 ms, the slave answers every 5 ms: a state can follow two commands.
    Each is measured with how long before the state it arrived, so the older one is not read 4 ms
    long; a command the slave never lists was lost and is not measured."""
    m = LinkMonitor(recent=4)
    m.on_command(1, 0.000)
    m.on_command(2, 0.004)
    m.on_command(3, 0.008)  # lost on the way
    m.on_command(4, 0.012)
    # 1 arrived at remote 100.0002 and 2 at 100.0042; the state at 100.0045 echoes 2, back at 0.0048
    assert m.on_state(0.0048, 2, 0.004, 100.0042, 100.0045, True, ((1, 0.0043), (2, 0.0003))) == \
        [pytest.approx(0.5), pytest.approx(0.5)]
    # 4 arrives at 100.0122 and the next state lists it; 3 is never measured
    assert m.on_state(0.0128, 4, 0.012, 100.0122, 100.0125, True, ((4, 0.0003),)) == \
        [pytest.approx(0.5)]
    assert 3 in m._unacked


def test_link_monitor_takes_a_burst_longer_than_a_state_lists_at_the_oldest_listed():
    """After a stall on an in-order link, six commands arrive at once and the state lists the newest
    four: the two older ones came with them, so they take the oldest listed one's hold."""
    m = LinkMonitor(recent=4)
    m.on_command(1, 0.000)
    assert m.on_state(0.001, 1, 0.000, 50.0004, 50.0005, True, ((1, 0.0001),)) == [pytest.approx(0.9)]
    for k in range(2, 8):
        m.on_command(k, 0.004 * (k - 1))  # 2..7 sent at 4..24 ms, all arriving at remote 50.100
    rtts = m.on_state(0.1002, 7, 0.024, 50.100, 50.1001, True, tuple((k, 0.0001) for k in range(4, 8)))
    assert sorted(rtts) == pytest.approx(sorted(100.1 - 4.0 * (k - 1) for k in range(2, 8)))

def test_histogram_and_jitter():
    h = Histogram()
    for v in (0.05, 0.3, 0.3, 7.0, 5000.0):
        h.add(v)
    assert sum(h.counts) == 5 and h.counts[0] == 1 and h.counts[-1] == 1
    j = Jitter()
    for k in range(100):
        j.add(k * 0.005, k * 0.005 + (0.001 if k % 2 else 0.0))
    assert j.jitter_s == pytest.approx(0.001, rel=0.05)


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.t += dt


def test_rate_keeps_the_period_and_counts_overruns():
    clock = FakeClock()
    rate = Rate(0.005, clock=clock, sleep=clock.sleep)
    for _ in range(10):
        rate.wait()
        clock.t += 0.001  # a light cycle
    assert rate.overruns == 0 and rate.summary(clock.t)["period_ms"]["p50"] == pytest.approx(5.0)
    clock.t += 0.02  # a stall: one overrun, no burst of catch-up cycles
    t_before = clock.t
    rate.wait()
    rate.wait()
    assert rate.overruns == 1 and clock.t == pytest.approx(t_before + 0.005)


def test_rate_counts_no_overrun_for_the_set_up_before_its_first_wait():
    clock = FakeClock()
    rate = Rate(0.005, clock=clock, sleep=clock.sleep)
    clock.t += 0.3  # sessions opened, buses bound, between the loop's rate made and its first cycle
    t_first = rate.wait()
    rate.wait()
    assert rate.overruns == 0 and clock.t == pytest.approx(t_first + 0.005)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 20), st.integers(-5, 5)), min_size=1, max_size=60),
       st.integers(1, 8))
def test_clock_offset_is_the_offset_of_the_minimum_round_trip_in_its_window(exchanges, window):
    """Against the plain definition, min over the last ``window`` (rtt, offset) pairs; small
    integers, so ties (equal round trips) are common."""
    c = ClockOffset(window)
    seen = []
    for rtt_ms, offset_ms in exchanges:
        # t1 = 0, t4 = rtt, zero hold: offset = t2 - rtt/2
        t2 = offset_ms + rtt_ms / 2.0
        got = c.add(0.0, t2, t2, float(rtt_ms))
        seen.append(got)
        assert c.offset_s == min(seen[-window:])[1]


def test_sequence_tracker_restart_forgets_the_numbers_and_keeps_the_counts():
    t = SequenceTracker()
    for seq in (1, 2, 4):
        t.accept(seq)
    t.restart()
    assert t.accept(1) and t.accept(2) and t.accept(5)
    assert (t.received, t.lost, t.restarts) == (6, 3, 1)  # 3 of the first run, 3 and 4 of the second


@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=200), st.integers(1, 50))
def test_the_sliding_minimum_is_the_least_of_its_window(values, window):
    """``common.sliding_min`` keyed by count gives min(values[-window:]) after every push, as the
    clock-offset filter and the slave's playout take it."""
    from common.sliding_min import SlidingMin

    least = SlidingMin(window)
    for n, v in enumerate(values):
        assert least.push(n, v) == min(values[max(0, n + 1 - window):n + 1])
