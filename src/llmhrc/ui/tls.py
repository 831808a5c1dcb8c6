"""HTTPS for the supervisor: WebXR needs a secure page, and a headset on the LAN is not localhost.

``certificate`` returns the files ``llmhrc serve --https`` listens with: the user's own (``--cert``
and ``--key``), or a self-signed one made on first use and kept under the data folder, valid for
this machine's names and addresses. A headset then trusts it once ("Advanced → proceed").
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import socket
from pathlib import Path

from llmhrc.core.errors import LlmhrcError
from llmhrc.core.paths import data_home

VALID_DAYS = 825  # the longest a browser accepts for a certificate


class CertificateError(LlmhrcError):
    """A certificate or key that cannot be used; the message says what to do."""


def certificate(cert: Path | None, key: Path | None, host: str) -> tuple[Path, Path]:
    """The (certificate, key) files to serve HTTPS with.

    Raises:
        CertificateError: only one of ``cert`` and ``key`` given, or a file missing or unreadable.
    """
    if (cert is None) != (key is None):
        raise CertificateError("give both --cert and --key (PEM files), or neither for a self-signed certificate")
    if cert is not None and key is not None:
        for what, path in (("certificate", cert), ("key", key)):
            if not path.is_file():
                raise CertificateError(f"the {what} file {path} does not exist")
            head = path.read_bytes()[:4096]
            if b"-----BEGIN" not in head:
                raise CertificateError(f"the {what} file {path} is not PEM (it should start with -----BEGIN …)")
        return cert, key
    folder = data_home() / "tls"
    names = sorted(_names(host))
    cert, key = folder / "supervisor.crt", folder / "supervisor.key"
    stamp = folder / "names.txt"
    if cert.is_file() and key.is_file() and stamp.is_file() and stamp.read_text().split() == names:
        return cert, key
    folder.mkdir(parents=True, exist_ok=True)
    _self_signed(cert, key, names)
    stamp.write_text("\n".join(names) + "\n")
    return cert, key


def _names(host: str) -> set[str]:
    """localhost, this machine's name and addresses, and ``host``."""
    names = {"localhost", "127.0.0.1", "::1", socket.gethostname()}
    if host not in ("0.0.0.0", "::", ""):
        names.add(host)
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            names.add(str(info[4][0]))
    except OSError:
        pass
    return names


def _self_signed(cert: Path, key: Path, names: list[str]) -> None:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    private = ec.generate_private_key(ec.SECP256R1())
    alt: list[x509.GeneralName] = []
    for n in names:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            alt.append(x509.DNSName(n))
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "llmhrc supervisor")])
    now = dt.datetime.now(dt.UTC)
    built = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(private.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .sign(private, hashes.SHA256())
    )
    key.write_bytes(
        private.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
    )
    key.chmod(0o600)
    cert.write_bytes(built.public_bytes(serialization.Encoding.PEM))
