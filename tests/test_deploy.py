from common.config import from_mapping, load_toml
from common.law_config import ControlLawConfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_law_config_is_the_papers_defaults():
    assert from_mapping(ControlLawConfig, load_toml(ROOT / "deploy" / "law.toml")["law"]) == ControlLawConfig()


# -- deploy/: host configs, Zenoh configs, systemd units, scripts ------------------------------------
import shutil
import subprocess
import sys

import pytest

from common.config import ConfigError
from common.transport import ZenohConfig, build_config
from teleforce.tools.certs import ROLES, HostCert, make_site
from teleforce.cli import _subparser, build_parser
from teleforce.configs import apply_command_options, merge_file_lists

DEPLOY = ROOT / "deploy"


def parse_with(role, path, *flags):
    parser = build_parser()
    argv = [role, "--config", str(path), *flags]
    apply_command_options(_subparser(parser, role), path, role)
    args = parser.parse_args(argv)
    merge_file_lists(args)
    return args


@pytest.mark.parametrize("role", ["slave", "master", "router"])
def test_shipped_host_configs_load_for_their_command(role):
    args = parse_with(role, DEPLOY / f"{role}.toml")
    assert str(args.zenoh_config).endswith("-tls.json5") and args.access_control.name == "access-control.json5"


def test_host_config_options_yield_to_flags_and_lists_are_replaced(tmp_path):
    host = tmp_path / "slave.toml"
    host.write_text('[slave]\nrate_hz = 100\nlisten = ["tcp/127.0.0.1:7000", "tcp/127.0.0.1:7001"]\n')
    args = parse_with("slave", host, "--rate-hz", "50")
    assert args.rate_hz == 50.0 and args.listen == ["tcp/127.0.0.1:7000", "tcp/127.0.0.1:7001"]
    assert parse_with("slave", host, "--listen", "tcp/127.0.0.1:9").listen == ["tcp/127.0.0.1:9"]


@pytest.mark.parametrize("table, message", [
    ('[slave]\nratehz = 100\n', "no option 'ratehz'"),
    ('[slave]\ncan_interface = "pcan"\n', "choose from"),
    ('[slave]\nlisten = "tcp/127.0.0.1:1"\n', "must be a list"),
    ('[salve]\n', "unknown table"),
])
def test_bad_host_configs_say_what_is_wrong(tmp_path, table, message):
    host = tmp_path / "bad.toml"
    host.write_text(table)
    with pytest.raises(ConfigError, match=message):
        parse_with("slave", host)


def test_every_zenoh_config_loads_with_the_site_certificates(tmp_path):
    pki = tmp_path / "pki"
    make_site(pki, "test", [HostCert.parse(r) for r in ROLES])
    for path in sorted((DEPLOY / "zenoh").glob("*.json5")):
        if path.name == "access-control.json5":
            continue
        tls = "-tls" in path.name
        role = next(r for r in ROLES if r in path.name) if tls else ""
        build_config(ZenohConfig(config_file=str(path), tls_dir=str(pki / role) if tls else "",
                                 access_control=str(DEPLOY / "zenoh" / "access-control.json5") if tls else ""))


def test_tls_dir_missing_a_certificate_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match=r"ca.pem \(the config.s root_ca_certificate\) does not exist"):
        build_config(ZenohConfig(config_file=str(DEPLOY / "zenoh" / "site-slave-tls.json5"), tls_dir=str(tmp_path)))
    with pytest.raises(ConfigError, match="no-such.json5"):
        build_config(ZenohConfig(access_control=str(tmp_path / "no-such.json5")))


def test_certificates_name_the_role_and_the_host(tmp_path):
    from cryptography import x509

    make_site(tmp_path, "site", [HostCert.parse("slave=ex5.site.lan,10.0.0.2")])
    assert (tmp_path / "slave" / "ca.pem").read_bytes() == (tmp_path / "ca.pem").read_bytes()  # the host's bundle
    cert = x509.load_pem_x509_certificate((tmp_path / "slave" / "slave.pem").read_bytes())
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    assert cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value == "slave"
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["ex5.site.lan"]
    assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["10.0.0.2"]
    cert.verify_directly_issued_by(ca)
    assert (tmp_path / "slave" / "slave-key.pem").stat().st_mode & 0o077 == 0  # the key is the owner's only
    assert not (tmp_path / "slave" / "ca-key.pem").exists()  # the CA's key never goes to a host
    make_site(tmp_path, "site", [HostCert.parse("display"), HostCert.parse("router@north=gw.north.lan")])
    for path in (tmp_path / "display" / "display.pem", tmp_path / "north" / "router.pem"):  # later hosts, same CA
        x509.load_pem_x509_certificate(path.read_bytes()).verify_directly_issued_by(ca)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_systemd_units_verify(tmp_path):
    venv = Path(sys.prefix)  # install.sh writes the units the same way, with its own prefix
    for unit in (DEPLOY / "systemd").glob("*.service"):
        text = unit.read_text().replace("@VENV@", str(venv)).replace("@PREFIX@", str(ROOT))
        (tmp_path / unit.name).write_text(text)
    units = sorted(str(p) for p in tmp_path.glob("*.service"))
    assert len(units) == 4
    proc = subprocess.run(["systemd-analyze", "verify", *units], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr


def test_scripts_explain_their_errors():
    for script in ("install.sh", "can-setup.sh"):
        assert subprocess.run(["sh", "-n", str(DEPLOY / script)]).returncode == 0
    bad = subprocess.run([str(DEPLOY / "install.sh"), "--frobnicate"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown argument" in bad.stderr
    bad = subprocess.run([str(DEPLOY / "install.sh"), "--systemd", "display"], capture_output=True, text=True)
    assert bad.returncode == 2 and "role must be" in bad.stderr
    bad = subprocess.run([str(DEPLOY / "can-setup.sh"), "can0", "fast"], capture_output=True, text=True)
    assert bad.returncode == 2 and "bit rate" in bad.stderr
    missing = subprocess.run([str(DEPLOY / "can-setup.sh"), "tfnocan9"], capture_output=True, text=True)
    assert missing.returncode == 1 and "no interface tfnocan9" in missing.stderr
