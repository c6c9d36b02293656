"""Latency experiments in simulated time: the impairment model, the arm model, the sweep's report."""

import csv
import math
import subprocess
import sys

import numpy as np
import pytest

from common.config import ConfigError
from common.impairment import Channel, Impairment, Schedule, Stage, StreamChannel, load_schedule
from master.arm_model import ArmConfig, ArmModel, PassivityObserver, oscillation_energy

pytestmark = pytest.mark.offline  # simulated time only: .ci/run runs these two at a time


def test_channel_delay_jitter_loss_blackout_bandwidth():
    ch = Channel(Schedule.constant(Impairment(delay_ms=50)))
    assert ch.decide(1.0, 100) == pytest.approx(1.05)
    ch = Channel(Schedule.constant(Impairment(delay_ms=50, jitter_ms=5)), seed=1)
    extra = np.array([ch.decide(0.0, 100) for _ in range(5000)]) - 0.05
    assert abs(extra.std() - 0.005) < 0.0008 and extra.min() >= -0.010 - 1e-12
    ch = Channel(Schedule.constant(Impairment(loss=0.2)), seed=2)
    lost = sum(ch.decide(0.0, 10) is None for _ in range(10000))
    assert 1800 < lost < 2200 and ch.dropped == lost
    ch = Channel(Schedule((Stage(0.0, Impairment()), Stage(10.0, Impairment(blackout_s=0.5)))))
    assert ch.decide(10.2, 10) is None and ch.decide(10.6, 10) == pytest.approx(10.6)
    ch = Channel(Schedule.constant(Impairment(bandwidth_kbps=80)))  # 100 bytes take 10 ms
    assert ch.decide(0.0, 100) == pytest.approx(0.0) and ch.decide(0.0, 100) == pytest.approx(0.01)


def test_gamma_jitter_is_never_early_and_has_the_asked_spread():
    ch = Channel(Schedule.constant(Impairment(delay_ms=50, jitter_ms=20, jitter_shape="gamma")), seed=3)
    extra = np.array([ch.decide(0.0, 100) for _ in range(20000)]) - 0.05
    assert extra.min() >= 0.0 and abs(extra.std() - 0.020) < 0.001
    assert abs(extra.mean() - 0.020 * math.sqrt(2.0)) < 0.001  # shape 2: mean √2·σ
    assert np.median(extra) < extra.mean()  # skewed: most wait a little, a few long


def test_bursty_loss_keeps_the_mean_and_comes_in_bursts():
    ch = Channel(Schedule.constant(Impairment(loss=0.05, loss_burst_packets=4.0)), seed=4)
    lost = [ch.decide(0.0, 10) is None for _ in range(200000)]
    bursts, run = [], 0
    for x in lost + [False]:
        if x:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    assert abs(np.mean(lost) - 0.05) < 0.005 and abs(np.mean(bursts) - 4.0) < 0.3
    independent = Channel(Schedule.constant(Impairment(loss=0.05)), seed=4)
    assert abs(np.mean([independent.decide(0.0, 10) is None for _ in range(50000)]) - 0.05) < 0.005


def test_a_stream_keeps_order_resends_what_is_lost_and_holds_through_a_blackout():
    jittery = StreamChannel(Channel(Schedule.constant(Impairment(delay_ms=50, jitter_ms=20)), seed=5))
    times = [jittery.arrival(k * 0.005, 100) for k in range(2000)]
    assert all(b >= a for a, b in zip(times, times[1:]))  # nothing overtakes
    datagrams = Channel(Schedule.constant(Impairment(delay_ms=50, jitter_ms=20)), seed=5)
    dtimes = [datagrams.decide(k * 0.005, 100) for k in range(2000)]
    assert any(b < a for a, b in zip(dtimes, dtimes[1:]))  # where datagrams do
    def one_loss_at(t, delay_ms, **kw):  # a link that loses what is sent in [t, t + 1 ms) only
        return Schedule((Stage(0.0, Impairment(delay_ms=delay_ms)), Stage(t, Impairment(delay_ms=delay_ms, loss=1.0)),
                         Stage(t + 0.001, Impairment(delay_ms=delay_ms))), **kw)

    lossy = StreamChannel(Channel(one_loss_at(1.0, 50), seed=6))
    assert lossy.arrival(1.0, 100) == pytest.approx(1.0 + 0.1 + 0.2 + 0.05) and lossy.retransmitted == 1  # the RTO
    # sent every 10 ms: resent on the duplicate acknowledgements of the next three, so a loss costs
    # a round trip (0.3 s) and three intervals, before the RTO (the round trip and 0.2 s)
    long = StreamChannel(Channel(one_loss_at(1.0, 150), seed=6))
    assert long.arrival(0.99, 100) == pytest.approx(0.99 + 0.15)
    assert long.arrival(1.0, 100) == pytest.approx(1.0 + 0.3 + 0.03 + 0.15) and long.retransmitted == 1
    # a copy lost too is found lost a round trip and a quarter later (RACK); recovery "rto" waits for the timeout
    twice = StreamChannel(Channel(Schedule((Stage(0.0, Impairment(delay_ms=150)),
                                            Stage(1.0, Impairment(delay_ms=150, loss=1.0)),
                                            Stage(1.34, Impairment(delay_ms=150)))), seed=6))
    twice.arrival(0.99, 100)
    assert twice.arrival(1.0, 100) == pytest.approx(1.0 + 0.33 + 0.405 + 0.15) and twice.retransmitted == 2
    rto = StreamChannel(Channel(one_loss_at(1.0, 150), seed=6), recovery="rto")
    rto.arrival(0.99, 100)
    assert rto.arrival(1.0, 100) == pytest.approx(1.0 + 0.5 + 0.15)
    dark = StreamChannel(Channel(Schedule((Stage(0.0, Impairment(delay_ms=10)),
                                           Stage(10.0, Impairment(delay_ms=10, blackout_s=0.5))))))
    assert dark.arrival(10.2, 100) == pytest.approx(10.51) and dark.arrival(10.3, 100) == pytest.approx(10.51)
    assert dark.arrival(10.6, 100) == pytest.approx(10.61)


def test_schedule_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[[stage]]\nat_s = 0\ndelay_ms = 20\n\n[[stage]]\nat_s = 5\nblackout_s = 0.3\n")
    s = load_schedule(f)
    assert s.at(1.0)[1].delay_ms == 20 and s.at(6.0)[1].blackout_s == 0.3
    assert s.at(6.0)[0] == 5.0 and s.at(1e6)[1].blackout_s == 0.3  # (when the stage began) no repeat: it holds
    f.write_text("repeat_s = 10\n" + f.read_text())
    r = load_schedule(f)
    assert r.at(23.0) == (20.0, r.stages[0].impairment) and r.at(26.0)[0] == 25.0
    assert r.round_trip_halved().at(1.0)[1].delay_ms == 10 and r.round_trip_halved().repeat_s == 10
    blackout = Channel(r)  # the blackout comes back every period
    assert blackout.decide(25.1, 100) is None and blackout.decide(35.2, 100) is None and blackout.decide(35.4, 100)
    f.write_text("repat_s = 10\n[[stage]]\nat_s = 0\n")
    with pytest.raises(ConfigError, match="repat_s"):
        load_schedule(f)
    f.write_text("repeat_s = 4\n[[stage]]\nat_s = 0\n[[stage]]\nat_s = 5\n")
    with pytest.raises(ConfigError, match="repeat_s"):
        load_schedule(f)


def test_the_link_profiles_load_cite_their_sources_and_say_what_they_assume():
    from teleforce.lab.profiles import PROFILE_DIR, load_profile, nominal, profile_names, resolve_profile

    assert {"lab", "4g", "5g", "starlink", "geo"} <= set(profile_names())
    for name in profile_names():
        text = (PROFILE_DIR / f"{name}.toml").read_text()
        assert "Source" in text and ("Assumed" in text or name == "lab"), name
        label, schedule, description = load_profile(name)
        assert label == name and description
    starlink = load_profile("starlink")[1]
    assert starlink.repeat_s == 15.0 and nominal(starlink).delay_ms == 50.0  # between its handovers
    assert nominal(load_profile("geo")[1]).delay_ms == 600.0
    with pytest.raises(ConfigError, match="known"):
        resolve_profile("6g")


def test_arm_model_follows_intention_and_yields_to_torque():
    arm = ArmModel(ArmConfig(reaction_s=0.0), 0.001)
    for _ in range(3000):
        y = arm.step(0.5, 0.0)
    assert y == pytest.approx(0.5 * 200 / 220, rel=0.01)  # grip spring against the centring spring
    for _ in range(3000):
        y_pushed = arm.step(0.5, 1.0)
    assert y_pushed < y - 0.2  # the motor pushes the hand back


def test_passivity_observer_and_oscillation_measure():
    p = PassivityObserver()
    p.add(motor_force_n=-2.0, velocity_mps=0.1, dt_s=0.01)  # motor resists the motion: absorbs
    assert p.energy_j > 0 and p.min_j == 0.0
    p.add(motor_force_n=2.0, velocity_mps=0.2, dt_s=0.01)  # motor drives the hand: generates
    assert p.min_j < 0
    t = np.arange(0, 10, 0.01)
    slow, fast = np.sin(2 * np.pi * 0.3 * t), np.sin(2 * np.pi * 0.3 * t) + 0.1 * np.sin(2 * np.pi * 4 * t)
    assert oscillation_energy(fast, 0.01) > 100 * oscillation_energy(slow, 0.01)


def _sweep(out, *extra):
    """The sweeps of the delay bounds, as they were set: over datagrams (reordering allowed)."""
    proc = subprocess.run([sys.executable, "-m", "teleforce.cli", "experiment", "latency", "--simulated",
                           "--link", "datagram", "--out", str(out), "--delays", "0,100,200", *extra],
                          capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    with (out / "results.csv").open() as fh:
        return out, list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """On the default machine, the paper's as identified."""
    return _sweep(tmp_path_factory.mktemp("latency"))


@pytest.fixture(scope="module")
def contact_sweep(tmp_path_factory):
    """Under the law's reading beyond the paper: T_s from the first contact."""
    out = tmp_path_factory.mktemp("latency-contact")
    (out / "law.toml").write_text('[law]\nnoticeable_torque = "contact"\n')
    return _sweep(out, "--config", str(out / "law.toml"))


def test_sweep_outputs(sweep):
    out, rows = sweep
    assert len(rows) == 6 and {r["control"] for r in rows} == {"conventional", "improved"}
    report = (out / "report.md").read_text()
    for png in ("compression-vs-delay.png", "rtt-histograms.png", "torque-traces.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG" and f"({png})" in report


def test_measured_rtt_follows_the_added_delay(sweep):
    for r in sweep[1]:
        assert float(r["rtt_p50_ms"]) == pytest.approx(float(r["delay_ms"]), abs=1.0)


def _compression(rows):
    return {(r["control"], float(r["delay_ms"])): float(r["foam_compression_felt_m"]) for r in rows}


def test_improved_feels_the_foam_earlier_at_every_delay_and_later_with_more_delay(sweep):
    """Felt at d_t of closing (the paper's reading), at well under the conventional compression."""
    comp = _compression(sweep[1])
    for d in (0.0, 100.0, 200.0):
        assert comp[("improved", d)] < 0.5 * comp[("conventional", d)]
    assert comp[("improved", 200.0)] > comp[("improved", 0.0)]  # delay: crushed further before it is felt
    assert all(not math.isnan(v) for v in comp.values())


@pytest.mark.long
def test_felt_at_first_contact_the_foam_is_felt_under_a_quarter_of_conventional_at_every_delay(contact_sweep):
    comp = _compression(contact_sweep[1])
    for d in (0.0, 100.0, 200.0):
        assert comp[("improved", d)] < 0.25 * comp[("conventional", d)]
    assert comp[("improved", 200.0)] > comp[("improved", 0.0)]


@pytest.fixture(scope="module")
def delay_sweep(tmp_path_factory):
    """Issue 13's sweep, two trials: improved and mediated at 0, 300 and 600 ms, 5 % loss, 20 ms jitter."""
    _, rows = _sweep(tmp_path_factory.mktemp("delay"), "--delays", "0,300,600", "--loss", "5", "--jitter-ms", "20",
                     "--rtt-budget-ms", "2000", "--control", "improved,mediated", "--trials", "2")
    return rows


def _mean(rows, control, delay, key):
    return float(np.mean([float(r[key]) for r in rows if r["control"] == control and float(r["delay_ms"]) == delay]))


@pytest.mark.long
def test_mediated_control_feels_the_foam_as_early_at_600_ms_as_improved_at_none(delay_sweep):
    """The foam felt within 0.5 cm of improved's 0 ms compression at every delay, every squeeze of
    the stepwise grasp felt, the oscillation at most 1.5x its 0 ms value, no fail-safe trip."""
    rows = delay_sweep
    base = _mean(rows, "improved", 0.0, "foam_compression_felt_m")
    for d in (0.0, 300.0, 600.0):
        assert _mean(rows, "mediated", d, "foam_compression_felt_m") <= base + 0.005, d
        assert _mean(rows, "mediated", d, "oscillation_energy") <= 1.5 * _mean(rows, "mediated", 0.0,
                                                                             "oscillation_energy"), d
    assert _mean(rows, "improved", 600.0, "foam_compression_felt_m") > base + 0.02  # without it, delay crushes the foam
    mediated = [r for r in rows if r["control"] == "mediated"]
    assert all(r["stepwise_felt"] == r["stepwise_steps"] and int(r["stepwise_steps"]) >= 4 for r in mediated)
    assert all(r["failsafe_trips"] == "0" and r["completed"] == "True" for r in rows)


@pytest.mark.long
def test_mediated_control_keeps_the_foam_k_tm_within_one_of_its_value_without_delay(delay_sweep):
    """Fig. 5 counts the closing from the slave's d* (``State.contact_d_m``): from the master's own
    last state with T = 0, a centimetre early over the jittered link, k_tm was 7 and 12 in trials
    where it is 3 without delay. Today's k_tm is about 22 and a trial's spreads by ±3, so this
    holds at the resolution of two trials alone: 24 and 21 without delay, 20 and 24 at 300 ms, 24
    and 23 at 600 ms (means 22.5, 22.0, 23.5: at 600 ms on the bound). Before the station's model
    let a held command stand for the ones the slave skips (``master/grasp_model.py``), 600 ms
    gave 23 and 19 against 23 and 23, and this test was an expected failure."""
    for d in (300.0, 600.0):
        assert abs(_mean(delay_sweep, "mediated", d, "foam_k_tm") - _mean(delay_sweep, "mediated", 0.0, "foam_k_tm")) <= 1.0


@pytest.mark.long
def test_mediated_control_keeps_the_foam_k_tm_where_improved_loses_it(delay_sweep):
    """The same mechanism at the scale of today's k_tm (about 22): under mediated control the
    foam's gain stays within a fifth of its value without delay at 300 and 600 ms; improved
    control, classifying from late states, loses more than that at 600 ms (37 % over six trials
    on the identified machine; more than half on the one before it, whose servo held twice the
    spool). At 300 ms improved's gain is bimodal by trial, 11 to 24 (six trials: 23, 24, 24, 19,
    11, 13, mean 19.0 against 21.8 without delay): a loss two trials cannot show, not asserted."""
    base = _mean(delay_sweep, "mediated", 0.0, "foam_k_tm")
    for d in (300.0, 600.0):
        assert abs(_mean(delay_sweep, "mediated", d, "foam_k_tm") - base) <= 0.2 * base, d
    assert _mean(delay_sweep, "improved", 600.0, "foam_k_tm") < 0.8 * _mean(delay_sweep, "improved", 0.0, "foam_k_tm")


@pytest.mark.parametrize("link", ["datagram", "stream"])
def test_the_masters_round_trip_reads_the_link_under_jitter(link):
    """300 ms added, 50 ms σ of jitter each way: the master's RTT p50 within 5 % of the round trip
    the link gave its messages (head-of-line waits included on a stream). It read 185 ms on a
    300 ms datagram link when it measured only states newer than the last (the fastest ones), 364 ms
    on a 385 ms stream while it measured the echoed command alone (the last of a burst), and 214 ms
    on the datagram link while an overtaken command was read from the newer one's echo (now each
    state lists the arrivals since the one before: ``State.recent_seqs``)."""
    from common.law_config import ControlLawConfig
    from teleforce.experiments.latency_sim import Condition, run_condition
    from teleforce.experiments.links import LinkModel

    cond = Condition("improved", 300.0, jitter_ms=50.0, rtt_budget_ms=5000.0, model=LinkModel(link))
    r = run_condition(cond, ControlLawConfig())
    assert abs(r["link_rtt_p50_ms"] - 300.0) <= (0.05 if link == "datagram" else 0.5) * 300.0, r["link_rtt_p50_ms"]
    assert abs(r["rtt_p50_ms"] - r["link_rtt_p50_ms"]) <= 0.05 * r["link_rtt_p50_ms"], r


def _link_runs(control="mediated", trials=5, **link):
    from common.law_config import ControlLawConfig
    from teleforce.experiments.latency_sim import Condition, run_condition
    from teleforce.experiments.links import LinkModel

    model = LinkModel("stream", **link.pop("model", {}))
    return [run_condition(Condition(control, trial=t, rtt_budget_ms=3000.0, model=model, **link), ControlLawConfig())
            for t in range(trials)]


def _profile(name):
    from teleforce.lab.profiles import load_profile, nominal

    label, schedule, _ = load_profile(name)
    return dict(delay_ms=nominal(schedule).delay_ms, profile=label, schedule=schedule)


@pytest.fixture(scope="module")
def links():
    """Mediated control, five trials per link, over an in-order stream (Zenoh's TCP): the lab's
    LAN as the reference, 4G, Starlink, and 300 ms with 50 ms of gamma jitter and 5 % loss in
    bursts of 3."""
    return {"lab": _link_runs(**_profile("lab")), "4g": _link_runs(**_profile("4g")),
            "starlink": _link_runs(**_profile("starlink")),
            "jitter": _link_runs(delay_ms=300.0, jitter_ms=50.0, loss=0.05,
                                 model=dict(jitter_shape="gamma", loss_burst_packets=3.0))}


@pytest.mark.long
@pytest.mark.parametrize("link", ["4g", "starlink", "jitter"])
def test_mediated_control_rides_out_a_jittery_in_order_link(links, link):
    """At most one fail-safe trip per trial (the slave's command timeout lengthens with the link's
    gaps and its round trip, within the blind run; its playout buffer smooths their bursts), the
    foam felt within 0.5 cm of its compression on the lab's LAN, the oscillation at most 1.5 times
    the LAN's. At 300 ms with 5 % bursty loss a loss holds the stream a round trip, a lost copy
    more: 2-9 trips per trial while the timeout followed the gaps alone, within 0.5 s."""
    ref, runs = links["lab"], links[link]
    base = np.mean([r["foam_compression_felt_m"] for r in ref])
    assert all(r["failsafe_trips"] <= 1 and r["completed"] for r in runs), [r["failsafe_trips"] for r in runs]
    assert abs(np.mean([r["foam_compression_felt_m"] for r in runs]) - base) <= 0.005
    assert np.mean([r["oscillation_energy"] for r in runs]) <= 1.5 * np.mean([r["oscillation_energy"] for r in ref])


@pytest.mark.long
@pytest.mark.parametrize("link", ["4g", "starlink", "jitter"])
def test_mediated_control_feels_every_step_of_the_stepwise_squeeze_over_a_jittery_link(links, link):
    assert all(r["stepwise_felt"] == r["stepwise_steps"] for r in links[link]), \
        [(r["stepwise_felt"], r["stepwise_steps"]) for r in links[link]]


@pytest.mark.long
@pytest.mark.parametrize("link", ["lab", "4g", "starlink", "jitter"])
def test_the_masters_round_trip_reads_each_link(links, link):
    """The master's RTT p50 within 5 % of the round trip the link gave its commands (each one's delay
    up plus the delay down of the first state sent after it arrived, head-of-line waits included;
    ``latency_sim.link_round_trip_p50_ms``), in every trial (on the lab's LAN within 0.1 ms)."""
    for r in links[link]:
        tolerance = 0.1 if link == "lab" else 0.05 * r["link_rtt_p50_ms"]
        assert abs(r["rtt_p50_ms"] - r["link_rtt_p50_ms"]) <= tolerance, (r["rtt_p50_ms"], r["link_rtt_p50_ms"])


def test_the_live_sweep_counts_the_links_trips_not_start_up_nor_the_let_go():
    from teleforce.experiments.latency_live import _trips

    log = "\n".join(f"2026-12-24 11:03:3{k},000 slave INFO {line}" for k, line in enumerate((
        "stopped: startup, cmd_timeout (cmd seq -1, RTT -1.00 ms)",
        "running: all clear (cmd seq 200, RTT -1.00 ms)",
        "stopped: cmd_timeout (cmd seq 203, RTT -1.00 ms)",  # the link not yet measured: start-up
        "running: all clear (cmd seq 368, RTT 861.26 ms)",
        "stopped: cmd_timeout (cmd seq 900, RTT 802.00 ms)",  # the link's
        "running: all clear (cmd seq 990, RTT 790.00 ms)",
        "stopped: owner_lost (cmd seq 15002, RTT 829.97 ms)")))  # the station exits: the let-go
    assert _trips(log) == 1
    assert _trips(log.replace("owner_lost", "cmd_timeout")) == 2  # a stop at the end that is no let-go
