"""The safety case as data: hazards, safety functions and where each is implemented, tested and measured.

One table, read by ``teleforce safety-report`` (which fills in this run's figures and test
outcomes) and by ``tests/test_safety_case.py`` (which fails when a reference names a module,
function or test that does not exist). References are ``path::qualified.name`` (a function or
method found in the file by its syntax tree, nothing imported) or a bare path (a config file).

Figures are keys into the evidence a report gathers:

- ``campaign:<kind>``: the fault campaign's time to neutral on the CAN bus (or, for bad input,
  how many trials no valve frame followed), ``campaign:latched``: stopped until re-enabled at
  centre over every timed kind, ``campaign:station``: the operator station dropping enable on
  stale state when the slave dies or freezes;
- ``test:<test id>``: the figures a test records (``record_property``) when it passes;
- ``paper:foam``: the foam's compression when felt, improved against conventional control;
- ``latency:guard``: the foam's deepest compression in its grasp over a 300 ms round trip (felt
  or not: what was crushed), improved against guarded control.

Standards are cited from public summaries: the clause texts themselves were not available to
check, so each reference names the principle and, where summaries give it, the clause.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Hazard:
    id: str
    name: str
    what: str


@dataclass(frozen=True, slots=True)
class SafetyFunction:
    id: str
    name: str
    hazards: tuple[str, ...]
    requirement: str  # one line
    standard: str  # the clause or principle it answers
    stop_category: str
    bound: str
    implemented_in: tuple[str, ...]
    tests: tuple[str, ...]
    figures: tuple[str, ...]
    reproduce: str  # the command that reproduces the figure


HAZARDS = (
    Hazard("H1", "unintended motion", "a valve opens that the operator did not command"),
    Hazard("H2", "motion that continues after a fault", "a crashed, frozen or cut-off part leaves a valve open"),
    Hazard("H3", "unexpected restart", "the machine moves again by itself when a fault clears"),
    Hazard("H4", "loss of the operator's control", "the operator's commands stop reaching the machine"),
    Hazard("H5", "a second operator", "two stations command one machine"),
    Hazard("H6", "a rogue host", "a host that is not the operator's station commands the machine"),
    Hazard("H7", "stale or replayed commands", "an old or repeated command is applied as new"),
    Hazard("H8", "sensor and valve-driver faults", "the slave acts on missing or wrong data, or its valves do not obey"),
    Hazard("H9", "crushing a load the operator cannot feel", "a soft object is crushed before its reaction is felt"),
    Hazard("H10", "delay", "the round trip grows until the operator acts on an old picture"),
)

_FAILSAFE = "tests/test_failsafe.py"
_CAMPAIGN = "teleforce faults --trials 20 --out out/faults (root)"

FUNCTIONS = (
    SafetyFunction(
        "SF1", "stop on loss of the command stream", ("H2", "H4"),
        "No valid command for 100 ms, or the round trip's link stalled: every valve neutral, latched. On a "
        "link that itself holds commands back (the master's stamps continuous, the arrivals in bursts) the "
        "timeout allows twice the longest such gap of the last 30 s that it allowed, or three times the "
        "path's round trip (the least of the last 5 s), at most 1 s (cmd_timeout_max_s), and stops anyway "
        "once the machine has moved 0.5 s at full speed on the last command (cmd_blind_run_s: 60 mm of the "
        "glove); a silence, a frozen master or a gap that stopped the machine never lengthens it.",
        "IEC 62745: automatic stop on loss of signal; ISO 15817: remote operator control",
        "0 at the valves (spools neutral: the cylinders hydraulically locked)",
        "neutral within 150 ms (100 ms timeout + cycles) on a clean link",
        ("slave/core.py::SlaveCore._active_faults", "slave/safety.py::SafetyLatch.update",
         "common/link_timeout.py::LinkTimeout.on_message"),
        (f"{_FAILSAFE}::test_master_sigstop_neutral_then_latched_until_centre",
         "tests/test_integration_nodes.py::test_valves_go_neutral_when_commands_stop",
         "tests/test_safety.py::TestSlaveCore::test_each_level_fault_stops",
         "tests/test_link_timeout.py::test_a_frozen_master_teaches_nothing_and_a_silence_never_lengthens_it"),
        ("campaign:master_freeze", "campaign:link_cut", "campaign:loss_20pct"), _CAMPAIGN),
    SafetyFunction(
        "SF2", "stop when the owning station's session ends", ("H2", "H4"),
        "The owner's Zenoh liveliness token gone: every valve neutral at once, latched.",
        "IEC 62745: automatic stop on loss of signal",
        "0 at the valves", "neutral within 50 ms",
        ("slave/core.py::SlaveCore.owner_gone", "slave/ownership.py::Ownership.lost"),
        (f"{_FAILSAFE}::test_master_sigkill_neutral_within_50_ms",
         "tests/test_ownership.py::test_lost_and_timeout_free_the_owner_only"),
        ("campaign:master_kill", "campaign:router_restart"), _CAMPAIGN),
    SafetyFunction(
        "SF3", "no restart without the operator", ("H3",),
        "After any stop the machine stays stopped until enable is pressed again with every stick at centre.",
        "ISO 12100 / IEC 60204-1: prevention of unexpected start-up; IEC 62745: restart only by a deliberate action",
        "—", "no valve frame off neutral after the fault clears with the stick out and enable pressed again",
        ("slave/safety.py::SafetyLatch._can_resume", "master/safety.py::OperatorLatch.update"),
        ("tests/test_safety.py::TestLatch::test_any_fault_stops_and_latches_until_re_enable_at_centre",
         f"{_FAILSAFE}::test_master_sigstop_neutral_then_latched_until_centre"),
        ("campaign:latched",), _CAMPAIGN),
    SafetyFunction(
        "SF4", "emergency stop", ("H1", "H4"),
        "The station's e-stop or a display's E-STOP: every valve neutral within a period, latched until "
        "released and re-enabled at centre.",
        "ISO 13850: emergency stop function; IEC 60204-1 9.2.2: stop categories",
        "0 at the valves (the hard-wired chain that removes power is the machine builder's)",
        "neutral within 25 ms (one slave period + bus)",
        ("slave/core.py::SlaveCore.on_estop", "master/safety.py::OperatorLatch.update",
         "slave/playout.py::PlayoutBuffer.push"),
        (f"{_FAILSAFE}::test_estop_neutral_within_a_period_and_latched",
         "tests/test_safety.py::TestOperatorLatch::test_estop_latches_until_released_and_re_enabled",
         "tests/test_playout.py::test_a_stop_is_applied_at_once_and_empties_the_buffer"),
        (f"test:{_FAILSAFE}::test_estop_neutral_within_a_period_and_latched", "campaign:estop"),
        f".venv/bin/python -m pytest {_FAILSAFE} -k estop -s"),
    SafetyFunction(
        "SF5", "passive stop on the enabling device", ("H1", "H4"),
        "Enable released at the station: every valve neutral, latched until pressed again at centre.",
        "IEC 62745: passive stop when the enabling device is released",
        "0 at the valves", "neutral within 50 ms",
        ("slave/core.py::SlaveCore._active_faults", "master/safety.py::OperatorLatch.update"),
        ("tests/test_safety.py::TestSlaveCore::test_each_level_fault_stops",
         "tests/test_safety.py::TestLatch::test_starts_stopped_and_needs_a_centred_enabled_command"),
        ("campaign:enable_released",), _CAMPAIGN),
    SafetyFunction(
        "SF6", "only fresh commands are applied", ("H7",),
        "A command not newer than the last applied one (old or repeated seq) is counted and never applied.",
        "IEC 62745: message freshness (sequence numbering)",
        "—", "no valve follows a replayed command",
        ("slave/core.py::SlaveCore.on_command", "common/latency.py::SequenceTracker"),
        ("tests/test_safety.py::TestSlaveCore::test_stale_commands_are_never_applied",
         "tests/test_integration_nodes.py::test_malformed_and_replayed_commands_are_counted_and_ignored"),
        ("campaign:stale_replayed_seq",), _CAMPAIGN),
    SafetyFunction(
        "SF7", "malformed input never moves a valve", ("H1", "H7"),
        "A malformed command or CAN frame is refused with its reason and counted; the loop goes on.",
        "IEC 62745: message integrity; ISO 19014-4: software for machine control systems (principle)",
        "—", "no valve follows 1 s of malformed commands at 1 kHz",
        ("common/messages.py::Message.try_decode", "slave/devices.py::DbcDevices.decode_command",
         "common/messages.py::RejectCounter.count"),
        ("tests/test_messages.py::test_bad_payloads_are_rejected_with_a_reason",
         "tests/test_fuzz.py::test_fuzz_message_decoder", "tests/test_can.py::test_corrupt_valve_frames_are_refused"),
        ("campaign:malformed_payloads",), _CAMPAIGN),
    SafetyFunction(
        "SF8", "one operator at a time", ("H5",),
        "The first station to enable at centre owns the machine; another's commands are refused and "
        "reported until the owner releases or is gone.",
        "ISO 15817: one remote control station in command (principle)",
        "—", "no valve follows a second station's commands",
        ("slave/ownership.py::Ownership.admit",),
        ("tests/test_ownership.py::test_other_masters_are_refused_and_reported_at_a_bounded_rate",
         "tests/test_deploy_hosts.py::test_second_master_is_refused_until_the_first_releases_or_dies"),
        ("campaign:second_master",), _CAMPAIGN),
    SafetyFunction(
        "SF9", "only the site's authorised station reaches the machine", ("H6",),
        "Mutual TLS with the site CA, and an access-control policy: only the master role may put commands.",
        "IEC 62745: protection against unauthorised control (principle); IEC 62443 (security, principle)",
        "—", "no valve follows a peer without a certificate or with another role's",
        ("teleforce/tools/certs.py::make_site", "common/transport.py::build_config", "deploy/zenoh/access-control.json5"),
        ("tests/test_deploy_hosts.py::test_mtls_and_access_control_keep_other_peers_from_moving_the_machine",
         "tests/test_deploy.py::test_every_zenoh_config_loads_with_the_site_certificates"),
        ("test:tests/test_deploy_hosts.py::test_mtls_and_access_control_keep_other_peers_from_moving_the_machine",),
        ".venv/bin/python -m pytest tests/test_deploy_hosts.py -k mtls -s (root)"),
    SafetyFunction(
        "SF10", "stop on missing or implausible sensor data", ("H8",),
        "Stroke or pressure frames missing for 50 ms or out of range: every valve neutral, latched.",
        "ISO 13849-1 / ISO 19014: detection of sensor faults (principle)",
        "0 at the valves", "neutral within 75 ms",
        ("slave/core.py::SlaveCore._active_faults", "slave/core.py::SlaveCore.on_frame"),
        (f"{_FAILSAFE}::test_sensor_silence_neutral_with_reason",
         "tests/test_safety.py::TestSlaveCore::test_sensor_timeout_and_range"),
        ("campaign:sensor_silence",), _CAMPAIGN),
    SafetyFunction(
        "SF11", "stop when the valve drivers fall silent or go neutral", ("H8",),
        "No VALVE_STATUS for 50 ms (power or bus lost), or the drivers report neutral: the slave stops, latched.",
        "ISO 13849-1: monitoring of the final element (principle)",
        "0 at the valves", "neutral within 75 ms",
        ("slave/core.py::SlaveCore._on_status", "slave/core.py::SlaveCore._active_faults"),
        ("tests/test_safety.py::TestSlaveCore::test_silent_valve_drivers_stop_the_machine",),
        ("campaign:valve_driver_loss",), _CAMPAIGN),
    SafetyFunction(
        "SF12", "valves neutral when the slave itself fails", ("H2",),
        "The valve drivers' own 50 ms command timeout, alive counter and CRC: a killed or frozen slave "
        "cannot leave a valve open.",
        "IEC 62745: automatic stop on loss of signal, at the receiver",
        "0 at the valves", "drivers neutral within 70 ms",
        ("slave/sim/valve_driver.py::ValveDriver.tick", "slave/sim/valve_driver.py::ValveDriver.on_frame"),
        (f"{_FAILSAFE}::test_slave_dies_or_freezes_and_the_valve_drivers_go_neutral",),
        ("campaign:slave_kill", "campaign:slave_freeze"), _CAMPAIGN),
    SafetyFunction(
        "SF13", "the station drops torque and enable on stale state", ("H4", "H10"),
        "No fresh state for 100 ms: the stick's torque falls to the centring spring; and enable drops until "
        "pressed again (on a jittery link after the state stream's lengthened timeout, at most 1.5 s: "
        "state_timeout_max_s; on a clean link 100 ms).",
        "IEC 62745: the operator is told of a lost link (principle)",
        "—", "enable dropped within 150 ms",
        ("master/safety.py::OperatorLatch.update",),
        ("tests/test_safety.py::TestOperatorLatch::test_stale_state_drops_enable_until_pressed_again",
         "tests/test_joystick_sdl.py::test_constant_force_follows_t_r_and_stops_when_stale"),
        ("campaign:station",), _CAMPAIGN),
    SafetyFunction(
        "SF14", "stop when the round trip exceeds its budget, slow down before", ("H10",),
        "Measured RTT (and its trend): warn at 100 ms, scale the speed at 200 ms, stop above the 250 ms budget.",
        "ISO 15817: loss of control when the link degrades (principle)",
        "0 at the valves (stop)", "neutral within 150 ms of the RTT passing the budget",
        ("master/latency_policy.py::LatencyPolicy.update", "slave/core.py::SlaveCore._active_faults"),
        ("tests/test_safety.py::test_latency_policy_levels_actions_and_hysteresis",
         "tests/test_safety.py::test_latency_policy_meets_a_rising_round_trip_ahead_of_it"),
        ("campaign:delay_spike",), _CAMPAIGN),
    SafetyFunction(
        "SF15", "a grasp is felt as soon as Fig. 5 tells soft from hard", ("H9",),
        "The noticeable torque T_s once the grasp is classified (d_t of closing for a soft object), and k_tm "
        "magnifying a soft object's reaction (paper Eq. 5–6).",
        "ISO 15817: feedback to the remote operator (principle); the paper's method",
        "—", "foam felt at d_t into the grasp (within 25 %), compressed under half of conventional control's",
        ("common/control_law.py::reaction_improved", "common/classifier.py::GraspClassifier"),
        ("tests/test_experiment_paper.py::test_improved_feels_the_soft_objects_where_the_paper_does",
         "tests/test_control_law.py::TestReaction::test_improved_adds_noticeable_torque_once_classified"),
        ("paper:foam",), "teleforce experiment paper --out out/paper"),
    SafetyFunction(
        "SF16", "over a delayed link the slave holds a closing the operator has not seen", ("H9", "H10"),
        "A grasp beginning while closing: the glove closes at most 2 mm past where Fig. 5 decides it (the "
        "contact, under reading contact) until a command that saw that state arrives; the guard only ever slows "
        "or stops a commanded motion.",
        "ISO 12100: inherently safe design, limiting the consequence of delay (principle)",
        "—", "applied spool between neutral and the commanded one, always; the foam crushed less than without it",
        ("slave/grasp_guard.py::GraspGuard.limit", "slave/grasp_guard.py::guarded_spool", "slave/core.py::SlaveCore.step"),
        ("tests/test_grasp_guard.py::test_the_slave_with_the_guard_applies_a_spool_between_neutral_and_the_commanded_one",
         "tests/test_grasp_guard.py::test_the_guard_holds_a_closing_the_master_has_not_seen"),
        ("latency:guard",),
        "teleforce experiment latency --simulated --delays 300 --control improved,guarded --trials 3 "
        "--rtt-budget-ms 2000 --out out/latency"),
)
