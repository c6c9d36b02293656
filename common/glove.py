"""The fork glove's finger-distance range and its non-dimensional form D (control-law.md)."""

D_OPEN_M = 0.76  # tips fully apart
D_CLOSED_M = -0.135  # tips crossed as far as they go


def normalised_distance(d_m: float, d_open_m: float = D_OPEN_M, d_closed_m: float = D_CLOSED_M) -> float:
    """D = d / 0.76 for d ≥ 0, d / 0.135 for d < 0, so D ∈ [−1, 1]; smaller D, more closed."""
    return d_m / d_open_m if d_m >= 0.0 else d_m / abs(d_closed_m)
