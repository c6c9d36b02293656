"""Every command the README and the guides show runs as written: its arguments parse with the real
``teleforce`` parser (nothing is executed), the scripts it names exist, and each command named
inline in the text exists with the options it is given."""

import re
import shlex
from pathlib import Path

import pytest

from teleforce.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^ *```(?:sh|bash)\n(.*?)^ *```", re.S | re.M)
INLINE = re.compile(r"`((?:\.venv/bin/)?teleforce [^`]+)`")


def _shell_commands(text: str) -> list[str]:
    """The commands of the document's sh blocks: continuations joined, comments and prompts off,
    ``a && b`` split."""
    out = []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip()
            if line and not line.startswith("#"):
                out += [part.strip().removesuffix("&").strip() for part in line.split("&&")]  # `cmd &`: in the background
    return out


def _argv(command: str) -> list[str] | None:
    """A teleforce command's arguments, or None when the command is another program's."""
    words = shlex.split(command)
    while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):
        words = words[1:]  # environment assignments
    if words and words[0] in ("teleforce", ".venv/bin/teleforce"):
        return words[1:]
    return None


def _subparser(argv: list[str]):
    """The parser of the (sub)command ``argv`` names, and the words after the command's name."""
    parser = build_parser()
    words = list(argv)
    while words:
        actions = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
        if not actions or words[0] not in actions[0].choices:
            break
        parser = actions[0].choices[words.pop(0)]
    return parser, words


def _all_commands():
    for doc in DOCS:
        for cmd in _shell_commands(doc.read_text()):
            yield pytest.param(cmd, id=f"{doc.name}: {cmd[:60]}")


def test_the_documents_show_commands():
    commands = [c for doc in DOCS for c in _shell_commands(doc.read_text())]
    assert len([c for c in commands if _argv(c) is not None]) >= 30, commands


@pytest.mark.parametrize("command", list(_all_commands()))
def test_each_shell_command_runs_as_written(command):
    argv = _argv(command)
    if argv is None:
        words = shlex.split(command)
        program = next(w for w in words if not re.fullmatch(r"[A-Z_]+=\S*", w))
        if program.startswith((".venv/bin/python", "python3")):
            script = next((w for w in words[words.index(program) + 1:] if w.endswith(".py")), None)
            assert script is None or (ROOT / script).exists(), command
        elif "/" in program and not program.startswith((".venv/", "/")):
            assert (ROOT / program).exists(), command  # a script of the repository: deploy/install.sh, ...
        return
    try:
        build_parser().parse_args(argv)
    except SystemExit as exc:  # --help exits 0 having printed the help
        assert exc.code == 0, f"`{command}` does not parse (exit {exc.code})"


def _inline_commands():
    for doc in DOCS:
        for span in INLINE.findall(doc.read_text()):
            yield pytest.param(span, id=f"{doc.name}: {span[:60]}")


@pytest.mark.parametrize("span", list(_inline_commands()))
def test_each_command_named_in_the_text_exists_with_its_options(span):
    """A mention in the text may be a pattern (``--plant FILE``) or part of a command: the command
    it names and the options it gives must exist."""
    argv = shlex.split(span.replace("…", ""))[1:]
    parser, rest = _subparser(argv)
    if rest and not rest[0].startswith("-") and not rest[0].isupper():  # COMMAND: a placeholder
        commands = any(a.__class__.__name__ == "_SubParsersAction" for a in parser._actions)
        positional = any(not a.option_strings for a in parser._actions)
        assert positional and not commands, f"`{span}`: {parser.prog} has no command {rest[0]!r}"
    known = {s for a in parser._actions for s in a.option_strings}
    for word in rest:
        if word.startswith("--"):
            assert word.split("=")[0] in known, f"`{span}`: {parser.prog} has no option {word}"
