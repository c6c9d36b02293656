"""The slave's command timeout: lengthened by a jittery link, never by a silence."""

import pytest

from common.config import ConfigError
from common.link_timeout import LinkTimeout, LinkTimeoutConfig


def feed(t, times, sent=None):
    for k, now in enumerate(times):
        t.on_message(now, sent[k] if sent else now)


def test_a_clean_link_keeps_the_base_timeout():
    t = LinkTimeout()
    feed(t, [k * 0.01 for k in range(1000)])
    assert t.timeout_s == 0.1 and t.longest_s == 0.1
    assert not t.expired(9.99 + 0.1) and t.expired(9.99 + 0.101)


def held_back(t, start_s, hold_s, n=200):
    """Commands sent every 10 ms from start_s, 50 ms on the way; the link holds those sent in
    hold_s from start_s + 0.1 s back, to release them together: a gap of hold_s + 10 ms."""
    sent = [start_s + k * 0.01 for k in range(n)]
    release = start_s + 0.1 + hold_s
    feed(t, [(release if start_s + 0.1 <= s < release else s) + 0.05 for s in sent], sent)


def test_a_link_that_holds_commands_back_lengthens_it_step_by_step_within_the_safe_maximum():
    t = LinkTimeout(LinkTimeoutConfig(base_s=0.1, max_s=0.5, margin=1.5))
    held_back(t, 0.0, 0.08)  # a gap the 0.1 s timeout allows: learned
    assert t.timeout_s == pytest.approx(1.5 * 0.09, abs=0.002)
    held_back(t, 2.0, 0.26)  # longer than the timeout of the moment: it stopped the machine, not learned
    assert t.timeout_s == pytest.approx(1.5 * 0.09, abs=0.002)
    for k, hold in enumerate((0.12, 0.18, 0.27)):  # each allowed gap teaches a longer one
        held_back(t, 4.0 + 2 * k, hold)
        assert t.timeout_s == pytest.approx(1.5 * (hold + 0.01), abs=0.002)
    held_back(t, 10.0, 0.4)
    assert t.timeout_s == 0.5  # never past the safe maximum


def test_a_frozen_master_teaches_nothing_and_a_silence_never_lengthens_it():
    t = LinkTimeout()
    # the master stops sending for 0.3 s (its stamps say so), then goes on
    sent = [k * 0.01 for k in range(100)] + [1.3 + k * 0.01 for k in range(100)]
    feed(t, [s + 0.002 for s in sent], sent)
    assert t.timeout_s == 0.1
    # while nothing arrives the timeout stays what it was
    assert t.expired(2.29 + 0.002 + 0.11)


def test_learned_gaps_age_out_of_the_window():
    t = LinkTimeout(LinkTimeoutConfig(window_s=2.0, margin=1.5))
    feed(t, [0.0, 0.09, 0.1], [0.0, 0.01, 0.02])  # a link gap of 0.09 s
    assert t.timeout_s == pytest.approx(0.135)
    feed(t, [0.21 + k * 0.01 for k in range(1, 300)])
    assert t.timeout_s == 0.1 and t.longest_s == pytest.approx(0.135)


def test_a_long_gap_allowed_stops_the_machine_once_it_has_moved_the_blind_run():
    t = LinkTimeout(LinkTimeoutConfig(base_s=0.1, max_s=1.0, blind_run_s=0.5, rtt_margin=2.0))
    t.on_message(0.0, 0.0, rtt_s=0.46)  # a long link: the timeout 0.92 s
    assert t.timeout_s == pytest.approx(0.92)
    # at a fifth of full speed a 0.91 s gap moves the machine 0.18 s' worth: allowed
    assert not any(t.expired(k * 0.01, 0.2) for k in range(1, 92))
    assert t.blind_s == pytest.approx(0.2 * 0.91)
    t.on_message(0.92, 0.91, rtt_s=0.46)
    # at full speed the same gap stops at 0.5 s, the blind run, before the timeout, and stays stopped
    stops = [k for k in range(1, 92) if t.expired(0.92 + k * 0.01, 1.0)]
    assert stops == list(range(51, 92)) and t.timeout_s == pytest.approx(0.92)
    t.on_message(1.9, 1.89, rtt_s=0.46)  # the gap that stopped the machine teaches nothing
    assert t.timeout_s == pytest.approx(0.92) and not t.expired(1.9, 1.0)


def test_the_paths_round_trip_lengthens_it_within_the_maximum():
    t = LinkTimeout(LinkTimeoutConfig(base_s=0.1, max_s=1.0, rtt_margin=3.0, rtt_window_s=5.0))
    t.on_message(0.0, 0.0, rtt_s=0.001)  # a LAN: the base timeout
    assert t.timeout_s == 0.1
    for k in range(1, 100):  # a long link: a lost segment holds the stream about a round trip
        t.on_message(k * 0.01, k * 0.01, rtt_s=0.2 + 0.1 * (k % 3))
    assert t.timeout_s == pytest.approx(0.1)  # the LAN's 1 ms is still the least of the window
    for k in range(100, 600):
        t.on_message(k * 0.01, k * 0.01, rtt_s=0.2 + 0.1 * (k % 3))
    assert t.timeout_s == pytest.approx(0.6)  # three times the path's (least) round trip, 0.2 s
    t.on_message(6.0, 6.0, rtt_s=0.5)
    assert t.timeout_s == pytest.approx(0.6)  # a round trip a stall lengthened allows nothing more
    for k in range(601, 1200):
        t.on_message(k * 0.01, k * 0.01, rtt_s=0.4)
    assert t.timeout_s == 1.0  # never past the maximum
    t.on_message(12.0, 12.0, rtt_s=-0.001)  # none measured: the window still holds its least
    assert t.timeout_s == 1.0
    t.on_message(17.5, 17.5, rtt_s=-0.001)  # and forgets it
    assert t.timeout_s == 0.1


def test_config_is_checked():
    with pytest.raises(ConfigError):
        LinkTimeoutConfig(base_s=0.2, max_s=0.1)
    with pytest.raises(ConfigError):
        LinkTimeoutConfig(base_s=0.2, blind_run_s=0.1)


def test_gaps_the_caller_marks_unlearned_teach_nothing_but_the_round_trip_still_counts():
    marked, unmarked = (LinkTimeout(LinkTimeoutConfig(base_s=0.1, max_s=0.5, margin=1.5)) for _ in range(2))
    for t in (marked, unmarked):
        held_back(t, 0.0, 0.08)  # learned: 1.5 times the 0.09 s gap, 0.135 s
    sent = [2.0 + k * 0.01 for k in range(100)]
    arrivals = [2.21 if 2.1 <= s < 2.21 else s for s in sent]  # a 0.12 s gap, which 0.135 s allows
    for s, a in zip(sent, arrivals):
        marked.on_message(a, s, learn=False)
        unmarked.on_message(a, s)
    assert unmarked.timeout_s == pytest.approx(1.5 * 0.12)
    assert marked.timeout_s == pytest.approx(0.135)
    marked.on_message(3.0, 3.0, rtt_s=0.15, learn=False)
    assert marked.timeout_s == pytest.approx(0.45)  # the path's round trip is no gap: it counts
