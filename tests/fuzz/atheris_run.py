"""Coverage-guided fuzzing with atheris (libFuzzer), where it installs: the same targets and oracles.

    .venv/bin/pip install atheris
    .venv/bin/python tests/fuzz/atheris_run.py message -runs=100000 -seed=1
    (targets: message, can_frame, law_config; any libFuzzer flag after the target)

A crash or an invalid input accepted stops the run with the input written to crash-*.
"""

import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for `targets` when run as a script

with atheris.instrument_imports():
    import common.config  # noqa: F401
    import common.messages  # noqa: F401
    import slave.can_codec  # noqa: F401
    from targets import TARGETS


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        sys.exit(f"usage: atheris_run.py {{{'|'.join(TARGETS)}}} [libFuzzer flags]")
    target = TARGETS[sys.argv.pop(1)]
    atheris.Setup(sys.argv, target)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
