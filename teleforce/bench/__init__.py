"""Benchmarks that print figures (``teleforce bench``); never timed assertions in tests.

One JSON with every figure: the full stack's round trip beside bare zenoh-python and raw UDP
(``bench.rtt``), the loops' period statistics and overruns, CPU per process and the CAN bus load
at the default rates, 1 vs 10 machine/station pairs on one Zenoh network (``bench.rates``), and
the simulator's speed. ``--quick`` shortens every run (under two minutes in all).
"""

from __future__ import annotations

import math
import os
import platform
import time

from common.law_config import ControlLawConfig
from slave.sim.machine import SimulatedMachine
from slave.sim.plant import default_plant, plant_or_default
from teleforce.loop import ClosedLoop, LoopConfig


def _machine_speed(sim_s: float, plant=None) -> float:
    """Plant alone, all four axes moving, 10 ms command period: simulated s per wall s."""
    machine = SimulatedMachine(plant)
    period = 0.01
    n = round(sim_s / period)
    started = time.perf_counter()
    for k in range(n):
        phase = 2.0 * math.pi * k * period / 4.0
        machine.command([0.6 * math.sin(phase + i) for i in range(4)])
        machine.advance(period)
        machine.sense()
    return sim_s / (time.perf_counter() - started)


def _loop_speed(sim_s: float, plant=None) -> float:
    """Plant + slave + master reaction law, glove moving: simulated s per wall s."""
    loop = ClosedLoop(LoopConfig(machine=plant or default_plant()))
    n = round(sim_s / loop.cfg.period_s)
    started = time.perf_counter()
    for k in range(n):
        sensed = loop.sense()
        loop.step(0.5 * math.sin(2.0 * math.pi * k * loop.cfg.period_s / 4.0), sensed)
    return sim_s / (time.perf_counter() - started)


def run_bench(quick: bool = False, progress=lambda line: None, plant_path=None) -> dict:
    from teleforce.bench import rates, rtt

    result = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform(), "processor": platform.processor()},
              "command": "teleforce bench" + (" --quick" if quick else "")}
    progress("simulator speed")
    result["simulator"] = simulator(quick, plant_or_default(plant_path))
    progress("round trip: raw UDP, bare zenoh-python, full stack")
    result["rtt"] = rtt.run(quick, rounds=1 if quick else 5)
    progress("sim + slave + master at their default rates: loops, CPU, CAN bus load")
    result["default_rates"] = rates.default_rates(5.0 if quick else 20.0, rtt.free_port,
                                                        40000 + os.getpid() % 20000, plant=plant_path)
    progress("scale: 1 and 10 pairs through one router")
    result["scale"] = rates.scale(5.0 if quick else 20.0, rtt.free_port)
    return result


def simulator(quick: bool = False, plant=None) -> dict:
    from teleforce.experiments.paper import run_control

    sim_s = 20.0 if quick else 120.0
    started = time.perf_counter()
    sim_total = 0.0
    for control in ("conventional", "improved"):
        _, summary = run_control(control, ControlLawConfig(), plant=plant)
        sim_total += summary["sim_time_s"]
    paper_wall = time.perf_counter() - started
    return {
        "simulator_x_real_time": round(_machine_speed(sim_s, plant), 1),
        "closed_loop_x_real_time": round(_loop_speed(sim_s, plant), 1),
        "paper_experiment_both_controls": {"sim_time_s": round(sim_total, 2), "wall_time_s": round(paper_wall, 3),
                                           "x_real_time": round(sim_total / paper_wall, 1)},
        "simulated_seconds_per_figure": sim_s,
    }
