"""A development certificate authority and the certificates a swarmpose deployment needs.

``swarmpose deploy certs`` (and ``deploy plan`` with TLS) call :func:`make_pki`: one CA,
one server certificate per router (subject alternative names = the host names and IP
addresses clients dial, always plus ``localhost`` and ``127.0.0.1`` so processes on the
router's own machine can use it too), and client certificates (``clientAuth``) for
mutual TLS, whose common name is what a Zenoh ACL ``cert_common_names`` subject matches.

Keys are ECDSA P-256 (fast handshakes, small certificates), written mode 0600.  This is
for tests and first deployments; docs/deployment.md explains how to use certificates from
a real CA instead (the files are ordinary PEM, nothing here is swarmpose-specific).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmpose.errors import SwarmposeError
from swarmpose.files import write_atomically

CA_NAME = "swarmpose development CA"
LOCAL_NAMES = ("localhost", "127.0.0.1")


@dataclass(frozen=True)
class Issued:
    """Paths of one issued certificate and its private key."""

    cert: Path
    key: Path


@dataclass(frozen=True)
class Pki:
    """What :func:`make_pki` wrote: the CA, router (server) and client certificates by name."""

    ca: Issued
    routers: dict[str, Issued]
    clients: dict[str, Issued]


def _write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> None:
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    write_atomically(path, pem, mode=0o600)


def _write_cert(cert: x509.Certificate, path: Path) -> None:
    write_atomically(path, cert.public_bytes(serialization.Encoding.PEM))


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "swarmpose"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _san(names: list[str]) -> x509.SubjectAlternativeName:
    entries: list[x509.GeneralName] = []
    for name in dict.fromkeys(names):  # keep order, drop duplicates
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(name)))
        except ValueError:
            if not name or any(c.isspace() or c in "/:@" for c in name):
                raise SwarmposeError(f"{name!r} is neither a host name nor an IP address") from None
            entries.append(x509.DNSName(name))
    return x509.SubjectAlternativeName(entries)


def _builder(subject: x509.Name, issuer: x509.Name, public_key: ec.EllipticCurvePublicKey,
             days: int) -> x509.CertificateBuilder:
    now = dt.datetime.now(dt.UTC)
    return (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer).public_key(public_key)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days)))


def _leaf(
    ca_key: ec.EllipticCurvePrivateKey, ca_cert: x509.Certificate, common_name: str,
    usages: list[x509.ObjectIdentifier], san: list[str], days: int,
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = ec.generate_private_key(ec.SECP256R1())
    builder = (_builder(_name(common_name), ca_cert.subject, key.public_key(), days)
               .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=True, key_encipherment=False, content_commitment=False,
                                            data_encipherment=False, key_agreement=False, key_cert_sign=False,
                                            crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
               .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
               .add_extension(_san(san), critical=False)
               .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False))
    return key, builder.sign(ca_key, hashes.SHA256())


def _check_label(label: str, what: str) -> None:
    if not label or not all(c.isalnum() or c in "-_." for c in label):
        raise SwarmposeError(f"{what} name {label!r} must be letters, digits, '-', '_' or '.'")


def make_pki(out: str | Path, routers: dict[str, list[str]], clients: list[str], days: int = 365) -> Pki:
    """Write ``ca.pem``/``ca-key.pem``, ``<router>.pem``/``<router>-key.pem`` and ``<client>.pem``/... to ``out``.

    ``routers`` maps a router's name to the host names / IPs it is reached at (SANs).
    """
    if days < 1:
        raise SwarmposeError(f"--days must be at least 1, got {days}")
    for label in [*routers, *clients]:
        _check_label(label, "certificate")
    clash = set(routers) & set(clients)
    if clash or "ca" in routers or "ca" in clients:
        taken = sorted(clash | {"ca"} & {*routers, *clients})
        raise SwarmposeError(f"certificate names must be distinct and not 'ca': {taken}")
    directory = Path(out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SwarmposeError(f"{out}: cannot create directory: {exc.strerror}") from None
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = (_builder(_name(CA_NAME), _name(CA_NAME), ca_key.public_key(), days)
               .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=True, key_encipherment=False, content_commitment=False,
                                            data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                            crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
               .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
               .sign(ca_key, hashes.SHA256()))
    ca = Issued(directory / "ca.pem", directory / "ca-key.pem")
    _write_cert(ca_cert, ca.cert)
    _write_key(ca_key, ca.key)

    def issue(label: str, usages: list[x509.ObjectIdentifier], san: list[str]) -> Issued:
        key, cert = _leaf(ca_key, ca_cert, label, usages, san, days)
        paths = Issued(directory / f"{label}.pem", directory / f"{label}-key.pem")
        _write_cert(cert, paths.cert)
        _write_key(key, paths.key)
        return paths

    # A router is a TLS server to its clients and a TLS client of the routers it links to.
    both = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    issued_routers = {r: issue(r, both, [*names, *LOCAL_NAMES]) for r, names in routers.items()}
    issued_clients = {c: issue(c, [ExtendedKeyUsageOID.CLIENT_AUTH], [c]) for c in clients}
    return Pki(ca=ca, routers=issued_routers, clients=issued_clients)
