"""Figures laid out like the paper's Figs. 9 and 10: f_s with f_pre; T_r with the T_s line and D; k_tm."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from common.law_config import ControlLawConfig  # noqa: E402

PHASE_NAMES = {"A": "free", "B": "closing", "C1": "concrete", "C2": "tyre", "C3": "foam",
               "C4": "foam stepwise", "D": "release"}


def _phase_spans(rows: list[dict]) -> list[tuple[str, float, float]]:
    spans: list[tuple[str, float, float]] = []
    for r in rows:
        if spans and spans[-1][0] == r["phase"]:
            spans[-1] = (spans[-1][0], spans[-1][1], r["t_s"])
        else:
            spans.append((r["phase"], r["t_s"], r["t_s"]))
    return spans


def paper_figure(rows: list[dict], control: str, law: ControlLawConfig, path: Path) -> None:
    t = [r["t_s"] for r in rows]
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 1.4]})
    ax_f, ax_t, ax_k = axes
    ax_f.plot(t, [r["f_s_n"] / 1e3 for r in rows], color="tab:blue", lw=0.9, label="$f_s$")
    ax_f.plot(t, [r["f_pre_n"] / 1e3 for r in rows], color="tab:orange", lw=0.9, ls="--", label="$f_{pre}$")
    ax_f.set_ylabel("force [kN]")
    ax_f.legend(loc="upper left", fontsize=8)

    ax_t.plot(t, [r["T_r"] for r in rows], color="tab:red", lw=0.9, label="$T_r$")
    ax_t.plot(t, [r["D"] for r in rows], color="tab:green", lw=0.9, label="$D$")
    ax_t.axhline(law.t_s, color="k", lw=0.8, ls=":", label=f"$T_s$ = {law.t_s:g}")
    ax_t.set_ylim(-0.3, 1.05)
    ax_t.set_ylabel("$T_r$, $D$ [-]")
    ax_t.legend(loc="upper left", fontsize=8, ncol=3)

    ax_k.step(t, [r["k_tm"] for r in rows], where="post", color="tab:purple", lw=1.0)
    ax_k.set_ylabel("$k_{tm}$ [-]")
    ax_k.set_xlabel("time [s]")
    ax_k.set_ylim(0, max(2, max(r["k_tm"] for r in rows) + 1))

    for phase, t0, t1 in _phase_spans(rows):
        for ax in axes:
            ax.axvline(t0, color="0.6", lw=0.6)
        ax_f.text((t0 + t1) / 2, 1.01, phase, transform=ax_f.get_xaxis_transform(), ha="center",
                  va="bottom", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.25)
    fig.suptitle(f"{control.capitalize()} control: fork glove, phases "
                 + ", ".join(f"{k} {v}" for k, v in PHASE_NAMES.items()), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
