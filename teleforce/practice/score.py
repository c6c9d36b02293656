"""Each practice grasp scored as the paper judges one (Section 5, Figs. 9–11): when the reaction
was first felt (the closing d* − d and the force rise f_s − f_s* at |T_r| ≥ T_s), how far the
object was squeezed when the learner stopped closing, and the gain k_tm and class the law reached.

A small state machine fed once per reaction with the time passed in. A grasp begins when the
simulated machine reports the object squeezed at all, and ends when the forks are clear of it for
``clear_s`` (or another object is asked for); its score comes out then.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True, slots=True)
class GraspScore:
    object: str
    control: str  # conventional, improved (the law's mode)
    felt: bool
    felt_closing_mm: float | None  # d* − d when |T_r| first reached T_s
    felt_force_kn: float | None  # f_s − f_s* then
    felt_compression_mm: float | None  # how far the object itself was squeezed then
    stopped_compression_mm: float  # when the stick first came back from closing (or the largest, if it never did)
    max_compression_mm: float
    peak_t_r: float
    k_tm: int
    object_class: str  # as the classifier (Fig. 5) left it: soft, hard or undetermined

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(slots=True)
class _Grasp:
    object: str
    d_star_m: float
    f_star_n: float
    felt: tuple[float, float, float] | None = None
    stopped_m: float | None = None
    closing: bool = False
    max_m: float = 0.0
    peak_t_r: float = 0.0
    k_tm: int = 1
    object_class: str = "undetermined"
    clear_since_s: float | None = None


class GraspScorer:
    def __init__(self, t_s: float, clear_s: float = 0.3) -> None:
        self.t_s = t_s
        self.clear_s = clear_s
        self._grasp: _Grasp | None = None

    @property
    def in_grasp(self) -> bool:
        return self._grasp is not None

    def update(self, now_s: float, obj: str, compression_m: float, d_m: float, f_s_n: float, y_glove: float,
               t_r: float, k_tm: int, object_class: str, control: str) -> GraspScore | None:
        g = self._grasp
        if g is None:
            if obj and compression_m > 0.0:
                self._grasp = _Grasp(obj, d_m, f_s_n)
            return None
        if obj != g.object:
            return self._end(control)
        if compression_m > 0.0:
            g.clear_since_s = None
        elif g.clear_since_s is None:
            g.clear_since_s = now_s
        elif now_s - g.clear_since_s >= self.clear_s:
            return self._end(control)
        g.max_m = max(g.max_m, compression_m)
        g.peak_t_r = max(g.peak_t_r, t_r)
        if g.felt is None and t_r >= self.t_s:
            g.felt = (g.d_star_m - d_m, f_s_n - g.f_star_n, compression_m)
        if y_glove > 0.0:
            g.closing = True
        elif g.closing and g.stopped_m is None:
            g.stopped_m = compression_m
        if object_class not in ("none", "undetermined"):
            g.k_tm, g.object_class = k_tm, object_class
        elif g.object_class == "undetermined":
            g.k_tm = k_tm
        return None

    def _end(self, control: str) -> GraspScore:
        g, self._grasp = self._grasp, None
        felt = g.felt
        return GraspScore(
            object=g.object, control=control, felt=felt is not None,
            felt_closing_mm=round(1000 * felt[0], 1) if felt else None,
            felt_force_kn=round(felt[1] / 1000, 3) if felt else None,
            felt_compression_mm=round(1000 * felt[2], 1) if felt else None,
            stopped_compression_mm=round(1000 * (g.stopped_m if g.stopped_m is not None else g.max_m), 1),
            max_compression_mm=round(1000 * g.max_m, 1), peak_t_r=round(g.peak_t_r, 3), k_tm=g.k_tm,
            object_class=g.object_class)
