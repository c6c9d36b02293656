"""The command line: --help explains every command; errors are clear and exit non-zero."""

import subprocess
import sys

import pytest

from teleforce.cli import main


def teleforce(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "teleforce.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("args", [[], ["experiment"], ["experiment", "paper"], ["calibrate"],
                                  ["calibrate", "f-pre"], ["bench"]])
def test_help(args):
    proc = teleforce(*args, "--help")
    assert proc.returncode == 0 and "usage: teleforce" in proc.stdout
    assert len(proc.stdout) > 200


def test_console_script_is_installed():
    from pathlib import Path

    exe = Path(sys.executable).parent / "teleforce"  # installed beside the environment's python
    assert exe.exists(), "the teleforce console script is not installed"
    assert subprocess.run([str(exe), "--help"], capture_output=True).returncode == 0


def test_missing_subcommand_is_an_error():
    proc = teleforce()
    assert proc.returncode == 2 and "required" in proc.stderr


def test_bad_config_is_reported(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[law]\nt_s = 3.0\n")
    assert main(["experiment", "paper", "--out", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert "t_s must lie in [0, 1)" in capsys.readouterr().err
    cfg.write_text("[lawz]\n")
    assert main(["experiment", "paper", "--out", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert "unknown table" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["demo"], ["sim"], ["slave"], ["master"], ["bench", "rtt"]])
def test_help_of_the_roles(args):
    proc = teleforce(*args, "--help")
    assert proc.returncode == 0 and "usage: teleforce" in proc.stdout


def test_bad_endpoint_is_a_clear_error():
    proc = teleforce("slave", "--listen", "127.0.0.1:7447", timeout=30)
    assert proc.returncode == 2 and "expected PROTOCOL/ADDRESS:PORT" in proc.stderr


def test_roles_start_at_their_priority(monkeypatch):
    from teleforce.launch import CLI, may_raise_priority, may_realtime, role_argv

    assert role_argv("record", "--x") == ["nice", "-n", "10", *CLI, "record", "--x"]
    for role, fifo in (("slave", "20"), ("sim", "20"), ("master", "10")):
        expected = ["chrt", "--fifo", fifo] if may_realtime(int(fifo)) else []
        assert role_argv(role)[:len(expected)] == expected and role_argv(role)[-1] == role
    monkeypatch.setenv("TELEFORCE_REALTIME", "0")  # the opt-out: nice −10 where permitted
    expected = ["nice", "-n", "-10"] if may_raise_priority(-10) else []
    assert role_argv("slave")[:len(expected)] == expected and role_argv("slave")[-1] == "slave"
