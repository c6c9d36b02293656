"""``teleforce certs``: a site's certificate authority and one certificate per host.

Zenoh's mutual TLS checks both ends against the site CA; its access control then tells the
roles apart by the certificate's common name, which is the role (``master``, ``slave``,
``router``, ``display``, or any extra name given). Each certificate also names its host in the
subject alternative names (DNS names and IP addresses), because a TLS client checks the name it
connected to. Keys are ECDSA P-256; private keys are written readable by the owner only.

Each host gets a directory to copy whole to its ``/etc/teleforce/pki``: ``OUT/<host>/ca.pem``,
``<role>.pem`` and ``<role>-key.pem``, where ``<host>`` is the label given (``router@site-b``)
or the role. The CA's key stays in ``OUT/ca-key.pem``, never on a host.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

ROLES = ("master", "slave", "router", "display")


def _plain(name: str) -> bool:
    return bool(name) and name.replace("-", "").replace("_", "").isalnum()


@dataclass(frozen=True, slots=True)
class HostCert:
    """``role`` is the certificate's common name; ``names`` its DNS names and IP addresses;
    ``label`` names the host's directory (several routers share the role ``router``)."""

    role: str
    names: tuple[str, ...]
    label: str = ""

    @classmethod
    def parse(cls, spec: str) -> "HostCert":
        """``ROLE[@LABEL]=NAME[,NAME...]``, e.g. ``slave=ex5.site.lan,10.0.0.2`` or
        ``router@north=gw.north.lan``; a bare ROLE gets localhost."""
        who, _, names = spec.partition("=")
        role, _, label = who.strip().partition("@")
        if not _plain(role) or (label and not _plain(label)):
            raise ValueError(f"--host {spec!r}: expected ROLE[@LABEL]=NAME[,NAME...] with plain names")
        listed = tuple(n.strip() for n in names.split(",") if n.strip()) or ("localhost", "127.0.0.1")
        return cls(role, listed, label or role)


def _name(common_name: str, site: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, site),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _san(names: tuple[str, ...]) -> x509.SubjectAlternativeName:
    entries: list[x509.GeneralName] = []
    for n in names:
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            entries.append(x509.DNSName(n))
    return x509.SubjectAlternativeName(entries)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(pem)


def _load_ca(out: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey] | None:
    cert_path, key_path = out / "ca.pem", out / "ca-key.pem"
    if not (cert_path.exists() and key_path.exists()):
        return None
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{key_path}: not an EC private key")
    return cert, key


def make_site(out: Path, site: str, hosts: list[HostCert], days: int = 825) -> list[Path]:
    """Create (or reuse) the CA in ``out`` and write each host's ``out/<label>/`` bundle.

    An existing CA in ``out`` is reused, so hosts can be added later without re-issuing the others.
    Returns the files written.
    """
    labels = [h.label for h in hosts]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two hosts with one label ({', '.join(sorted(labels))}): give each ROLE@LABEL")
    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.timezone.utc)
    start = now - dt.timedelta(minutes=5)  # hosts whose clocks lag a little still accept it
    written: list[Path] = []
    loaded = _load_ca(out)
    if loaded is None:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_name = _name(f"{site} teleforce CA", site)
        ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
              .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
              .not_valid_before(start).not_valid_after(now + dt.timedelta(days=3650))
              .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
              .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                           content_commitment=False, key_encipherment=False,
                                           data_encipherment=False, key_agreement=False,
                                           encipher_only=False, decipher_only=False), critical=True)
              .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
              .sign(ca_key, hashes.SHA256()))
        (out / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
        _write_key(out / "ca-key.pem", ca_key)
        written += [out / "ca.pem", out / "ca-key.pem"]
    else:
        ca, ca_key = loaded
    for host in hosts:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(_name(host.role, site)).issuer_name(ca.subject)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(start).not_valid_after(now + dt.timedelta(days=days))
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(_san(host.names), critical=False)
                # Every role both listens and connects (peers, routers): server and client auth.
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                               critical=False)
                .sign(ca_key, hashes.SHA256()))
        bundle = out / host.label
        bundle.mkdir(exist_ok=True)
        (bundle / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
        (bundle / f"{host.role}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(bundle / f"{host.role}-key.pem", key)
        written += [bundle / "ca.pem", bundle / f"{host.role}.pem", bundle / f"{host.role}-key.pem"]
    return written
