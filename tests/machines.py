"""Checks of the paper's qualitative results run on two machines: the identified one, where some
are expected failures (a finding, stated in the README), and the first wave's textbook one."""

import pytest


def on_both_machines(identified: str, textbook: str, fails_because: str):
    """Parametrise ``which`` over the two fixtures; strict xfail on the identified machine."""
    return pytest.mark.parametrize("which", [
        pytest.param(identified, marks=pytest.mark.xfail(
            strict=True, reason=f"on the identified machine {fails_because}; README")),
        textbook])
