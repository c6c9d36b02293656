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


class SensorModel:
    """Reads true strokes and pressures as the sensors would report them.

    Plain floats for the four axes (numpy's per-call overhead on four elements was most of a
    read's cost), the noise drawn ``BLOCK`` reads at a time: the generator's stream is the same
    whatever the size of the draws, so the readings are those of one draw per read.
    """

    BLOCK = 512

    def __init__(self, params: SensorParams, rng: np.random.Generator) -> None:
        self._p = params
        self._rng = rng
        self._noise: list[float] = []
        self._next = 0

    def _draw(self, k: int) -> list[float]:
        if self._next + k > len(self._noise):
            self._noise = self._noise[self._next:] + self._rng.standard_normal(k * self.BLOCK).tolist()
            self._next = 0
        out = self._noise[self._next:self._next + k]
        self._next += k
        return out

    def read(self, stroke_m, p_c_pa, p_r_pa, stroke_max_m) -> tuple[list[float], list[float], list[float]]:
        p = self._p
        n = len(stroke_m)
        noise = self._draw(3 * n)  # then quantised: round() is half to even, as numpy's
        sy, lsb_y, sp, lsb_p, p_max = p.stroke_noise_m, p.stroke_lsb_m, p.pressure_noise_pa, p.pressure_lsb_pa, \
            p.pressure_max_pa
        y, pc, pr = [0.0] * n, [0.0] * n, [0.0] * n
        for i in range(n):
            y[i] = min(max(round((stroke_m[i] + sy * noise[i]) / lsb_y) * lsb_y, 0.0), stroke_max_m[i])
            pc[i] = min(max(round((p_c_pa[i] + sp * noise[n + i]) / lsb_p) * lsb_p, 0.0), p_max)
            pr[i] = min(max(round((p_r_pa[i] + sp * noise[2 * n + i]) / lsb_p) * lsb_p, 0.0), p_max)
        return y, pc, pr
