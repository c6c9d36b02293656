"""Stroke and pressure sensors of the simulated machine: Gaussian noise, then quantisation.

Figures of the sensor classes the paper's machine carries: a magnetostrictive stroke sensor
(resolution 10 µm, noise of a few µm) and a 0–25 MPa pressure transmitter on each chamber
(noise about 10 kPa, 1 kPa steps), read by the slave over CAN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.config import bounded, check_bounds, require


@dataclass(frozen=True, slots=True)
class SensorParams:
    stroke_noise_m: float = bounded(5e-6, 0.0, 1e-3)
    stroke_lsb_m: float = bounded(1e-5, 1e-7, 1e-3)
    pressure_noise_pa: float = bounded(1e4, 0.0, 1e6)
    pressure_lsb_pa: float = bounded(1e3, 1.0, 1e5)
    pressure_max_pa: float = bounded(25e6, 1e6, 100e6)

    def __post_init__(self) -> None:
        check_bounds(self)
        require(self.stroke_lsb_m > 0.0 and self.pressure_lsb_pa > 0.0, "sensor steps must be > 0")


def quantise(value: np.ndarray, lsb: float) -> np.ndarray:
    return np.round(value / lsb) * lsb


class SensorModel:
    """Reads true strokes and pressures as the sensors would report them."""

    def __init__(self, params: SensorParams, rng: np.random.Generator) -> None:
        self._p = params
        self._rng = rng

    def read(self, stroke_m: np.ndarray, p_c_pa: np.ndarray, p_r_pa: np.ndarray,
             stroke_max_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self._p
        n = len(stroke_m)
        noise = self._rng.standard_normal(3 * n)
        y = quantise(stroke_m + p.stroke_noise_m * noise[:n], p.stroke_lsb_m)
        pc = quantise(p_c_pa + p.pressure_noise_pa * noise[n:2 * n], p.pressure_lsb_pa)
        pr = quantise(p_r_pa + p.pressure_noise_pa * noise[2 * n:], p.pressure_lsb_pa)
        return (np.clip(y, 0.0, stroke_max_m), np.clip(pc, 0.0, p.pressure_max_pa),
                np.clip(pr, 0.0, p.pressure_max_pa))
