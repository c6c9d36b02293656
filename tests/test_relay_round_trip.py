"""The relay's measure of the round trip it gave: commands paired with the states sent after them,
as the simulated sweep's truth is, and read back from its log."""

import logging

import numpy as np
import pytest

from teleforce.experiments.links import link_round_trip_p50_ms
from teleforce.lab.relay import GatedStream, RoundTrips, _log_delays, link_rtt_p50_ms
from common.impairment import Channel, Impairment, Schedule


def test_a_command_is_paired_with_the_first_state_sent_after_it_was_delivered():
    trips = RoundTrips()
    trips.up(0.000, 0.150, 10)  # a command, 150 ms up
    trips.down(0.140, 0.300, 50)  # a state sent before the command arrived: not its answer
    assert trips.trips_ms.n == 0
    trips.down(0.155, 0.290, 50)  # the first one after: 135 ms down
    assert trips.trips_ms.n == 10
    assert trips.trips_ms.summary()["p50"] == pytest.approx(285.0, rel=0.005)
    trips.down(0.160, 0.400, 50)  # a later state answers nothing more
    assert trips.trips_ms.n == 10


def test_it_agrees_with_the_simulated_truth_where_the_sum_of_medians_does_not():
    """Skewed delays each way on in-order streams (a late chunk holds back the ones behind it): the
    median round trip lies above the sum of the two medians."""
    rng = np.random.default_rng(3)

    def stream(sent):
        arrival = np.maximum.accumulate(sent + 0.15 + rng.gamma(2.0, 0.035, sent.size))
        return arrival - sent

    up_sent, down_sent = np.arange(0.0, 60.0, 0.005), np.arange(0.0025, 60.0, 0.005)
    up_delay, down_delay = stream(up_sent), stream(down_sent)
    trips = RoundTrips()
    events = [(s + d, "up", s) for s, d in zip(up_sent, up_delay)] + [(s + d, "down", s) for s, d in zip(down_sent, down_delay)]
    for written, kind, read in sorted(events):  # the relay learns of each chunk as it writes it
        (trips.up if kind == "up" else trips.down)(read, written, 1)
    truth = link_round_trip_p50_ms(list(zip(up_sent + up_delay, up_delay)), list(zip(down_sent, down_delay)))
    medians = (np.median(up_delay) + np.median(down_delay)) * 1e3
    assert trips.trips_ms.summary()["p50"] == pytest.approx(truth, rel=0.005)
    assert truth - medians > 5.0  # the old reference read the link ~2 % short


def test_the_log_line_reads_back_as_the_busiest_connections_round_trip(caplog):
    quiet = Schedule.constant(Impairment())
    with caplog.at_level(logging.INFO, logger="teleforce.relay"):
        for k, (n, ms) in enumerate([(10, 50.0), (1000, 300.0)]):
            trips = RoundTrips()
            trips.up(0.0, ms / 2e3, n)
            trips.down(ms / 2e3, ms / 1e3, n)
            _log_delays(k, GatedStream(Channel(quiet)), GatedStream(Channel(quiet)), trips)
    assert link_rtt_p50_ms(caplog.text) == pytest.approx(300.0, rel=0.005)
