"""The recorder's rotation: every file complete and readable, nothing lost across the split."""

from mcap.reader import make_reader

from common.keys import Keys
from common.messages import Event
from teleforce.record import Recorder

KEYS = Keys("ex5")


def _event(k: int) -> bytes:
    return Event("slave/s", 1_000 + k, "running", "x" * 200, k, 0.5).encode()


def test_a_rotating_recording_is_complete_files_that_together_hold_every_message(tmp_path):
    rec = Recorder(tmp_path / "run.mcap", KEYS, split_bytes=20_000)
    for k in range(600):
        rec.add(KEYS.event, _event(k))
        if k % 50 == 49:
            rec.flush()
    rec.close()
    assert len(rec.files) >= 3 and rec.files[0].name == "run-0000.mcap" and not (tmp_path / "run.mcap").exists()
    seqs = []
    for path in rec.files:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            assert reader.get_summary() is not None  # finished: summary and footer written
            seqs += [m.sequence for _, _, m in reader.iter_messages()]
    assert seqs == list(range(600))


def test_without_a_split_one_file(tmp_path):
    rec = Recorder(tmp_path / "run.mcap", KEYS)
    rec.add(KEYS.event, _event(0))
    rec.close()
    assert rec.files == [tmp_path / "run.mcap"]
