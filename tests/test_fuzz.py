"""Property-based fuzzing (hypothesis) of the message and CAN decoders, the config and plant loaders.

Every target must reject bad input with its own error and accept nothing its oracle (written
from the protocol document and the DBC) calls invalid; anything else is a crash. The count per
target is TELEFORCE_FUZZ_EXAMPLES (CI: the default below; the documented fuzz run: 100 000),
with a fixed seed, so a failure reproduces.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import msgpack
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from common.config import dump_toml, to_mapping
from common.messages import VERSION, Command, State
from common.law_config import ControlLawConfig
from fuzz.targets import _crc8, can_frame, law_config, message, plant_file
from slave.sim.plant import PAPER_PLANT

pytestmark = pytest.mark.offline  # simulated time only: .ci/run runs these two at a time

EXAMPLES = int(os.environ.get("TELEFORCE_FUZZ_EXAMPLES", "1500"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=False,
                suppress_health_check=list(HealthCheck))

ANY = st.one_of(st.none(), st.booleans(), st.integers(min_value=-(1 << 63), max_value=(1 << 64) - 1),
                st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=80),
                st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-(1 << 63), (1 << 63) - 1)
                         | st.booleans(), max_size=6),
                st.dictionaries(st.text(max_size=5), st.integers(-(1 << 63), (1 << 63) - 1), max_size=3))

VALID_CMD = Command(seq=7, master="m", stamp_ns=5, y_m=(0.1, -0.2, 0.0, 1.0), enable=True, estop=False,
                    rtt_ms=0.5).as_dict()
VALID_STATE = State(seq=1, slave="s", stamp_ns=9, cmd_seq=7, cmd_stamp_ns=5, cmd_rx_ns=8, hold_ns=1,
                    y_s_m=(0.1,) * 4, ydot_s_mps=(0.0,) * 4, p_c_pa=(1e6,) * 4, p_r_pa=(1e6,) * 4,
                    f_s_n=(100.0,) * 4, d_m=0.5, spool=(0.0,) * 4, safety="running", faults=()).as_dict()


@st.composite
def mutated(draw, body):
    """A valid body with some fields replaced, removed or added, and the version sometimes off."""
    out = {"v": draw(st.sampled_from([VERSION, VERSION, VERSION, VERSION - 1, VERSION + 1, True, float(VERSION)])), **body}
    for key in draw(st.lists(st.sampled_from(sorted(body)), max_size=3)):
        out[key] = draw(ANY)
    for key in draw(st.lists(st.sampled_from(sorted(body)), max_size=1)):
        out.pop(key, None)
    if draw(st.booleans()) and draw(st.booleans()):
        out[draw(st.text(max_size=8))] = draw(ANY)
    return msgpack.packb(out, use_bin_type=draw(st.booleans()))


PAYLOADS = st.one_of(st.binary(max_size=700), mutated(VALID_CMD), mutated(VALID_STATE))


@seed(20261213)
@FUZZ
@given(PAYLOADS)
def test_fuzz_message_decoder(data):
    message(data)


@st.composite
def near_valid_valve_frames(draw):
    body = draw(st.binary(min_size=7, max_size=7))
    return bytes([0]) + body + bytes([_crc8(body)])  # a correct CRC: the range checks get exercised


@seed(20261213)
@FUZZ
@given(st.one_of(st.binary(min_size=1, max_size=12), near_valid_valve_frames()))
def test_fuzz_can_decoder(data):
    can_frame(data)


DEFAULT_LAW = to_mapping(ControlLawConfig())
TOML_VALUE = st.one_of(st.booleans(), st.integers(min_value=-(1 << 63), max_value=(1 << 63) - 1),
                       st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                       st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=4))


@st.composite
def mutated_toml(draw):
    law = dict(DEFAULT_LAW)
    for key in draw(st.lists(st.sampled_from(sorted(law)), max_size=3)):
        law[key] = draw(TOML_VALUE)
    if draw(st.booleans()):
        law[draw(st.sampled_from(["mode_", "extra", "t_S"]))] = draw(TOML_VALUE)
    try:
        text = dump_toml({"law": law})
    except Exception:  # a value our writer does not write (not the loader's business)
        text = "[law]\n"
    if draw(st.booleans()):  # and some damage to the text itself
        i = draw(st.integers(min_value=0, max_value=max(0, len(text) - 1)))
        text = text[:i] + draw(st.text(max_size=4)) + text[i + 1:]
    return text.encode("utf-8", "surrogatepass") if draw(st.booleans()) else text.encode("utf-8", "replace")


@seed(20261213)
@FUZZ
@given(st.one_of(st.binary(max_size=300), mutated_toml()))
def test_fuzz_config_loader(data):
    law_config(data)


PLANT_TEXT = PAPER_PLANT.read_text()


@st.composite
def mutated_plant(draw):
    """The default plant file with a few values replaced, keys renamed or text damaged."""
    lines = PLANT_TEXT.splitlines()
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        i = draw(st.integers(min_value=0, max_value=len(lines) - 1))
        if " = " in lines[i]:
            key = lines[i].split(" = ")[0]
            value = draw(st.one_of(st.floats(allow_nan=False, width=32).map(repr), st.integers().map(str),
                                   st.sampled_from(['"x"', "true", "[]", "[1.0, 2.0]", "inf", "-0.0"])))
            lines[i] = f"{draw(st.sampled_from([key, key + '_x']))} = {value}"
        else:
            lines[i] = draw(st.text(max_size=8))
    return "\n".join(lines).encode("utf-8", "replace")


@seed(20261214)
@FUZZ
@given(mutated_plant())
def test_fuzz_plant_loader(data):
    plant_file(data)


@pytest.mark.long
@pytest.mark.skipif(importlib.util.find_spec("atheris") is None, reason="atheris does not install here")
@pytest.mark.parametrize("target", ["message", "can_frame", "law_config"])
def test_atheris_finds_nothing(target, tmp_path):
    """Coverage-guided (libFuzzer) on the same targets and oracles, a fixed seed and a bounded count."""
    runs = max(EXAMPLES * 10, 10_000)
    proc = subprocess.run([sys.executable, str(Path(__file__).parent / "fuzz" / "atheris_run.py"), target,
                           f"-runs={runs}", "-seed=1", f"-artifact_prefix={tmp_path}/"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0 and f"Done {runs} runs" in proc.stderr, proc.stderr[-3000:]
