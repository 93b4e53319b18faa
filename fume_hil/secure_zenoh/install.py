"""A secure zenoh bench installed into a folder: the shipped router and role files with a fresh password
per role (and the router's ``credentials.txt``), and with ``tls=True`` a private certificate authority,
the router's certificate and one client certificate per role (made by the ``openssl`` program), every
endpoint on zenoh's TLS transport and the router requiring each client's certificate (mutual TLS).

A node then needs the password of a role and a certificate the bench's authority signed: a copied
password alone no longer connects, and nothing crosses the link in the clear.
"""

from __future__ import annotations

import secrets
import shutil
import subprocess
from pathlib import Path

from fume_hil.errors import InputError
from fume_hil.secure_zenoh import PASSWORD_PLACEHOLDER, ROLES, config_path

CA = "ca"
ROUTER = "router"
DAYS = 365
# The router's names: clients check the certificate against the host they connect to.
ROUTER_NAMES = "DNS:localhost,IP:127.0.0.1"
# The shipped files' endpoint, and the line TLS settings go after.
TCP_ENDPOINT = '"tcp/127.0.0.1:7447"'
TRANSPORT = "transport: {"


def install(folder: Path, tls: bool = False) -> dict[str, str]:
    """Writes the bench into ``folder`` (created if need be); returns each role's password."""
    folder.mkdir(parents=True, exist_ok=True)
    passwords = {role: secrets.token_hex(16) for role in ROLES}
    if tls:
        make_certificates(folder)
    for name in (ROUTER, *ROLES):
        text = config_path(name).read_text()
        if name != ROUTER:
            # Its opening comment tells a user to set the password: done here.
            body = text[text.index("\n{") + 1 :].replace(PASSWORD_PLACEHOLDER, passwords[name])
            text = f"// fume's {name}, as `fume secure-zenoh` installed it: its own password is set.\n{body}"
        if tls:
            text = _on_tls(text, name)
        (folder / f"{name}.json5").write_text(text)
    credentials = folder / "credentials.txt"
    credentials.write_text("".join(f"{role}:{passwords[role]}\n" for role in ROLES))
    credentials.chmod(0o600)
    return passwords


def _on_tls(text: str, name: str) -> str:
    if TCP_ENDPOINT not in text or text.count(TRANSPORT) != 1:
        raise ValueError(f"{name}.json5: not the shipped layout (one {TCP_ENDPOINT}, one {TRANSPORT!r})")
    if name == ROUTER:
        settings = (
            f'root_ca_certificate: "{CA}.pem", listen_certificate: "{ROUTER}.pem", '
            f'listen_private_key: "{ROUTER}.key", enable_mtls: true'
        )
    else:
        settings = (
            f'root_ca_certificate: "{CA}.pem", connect_certificate: "{name}.pem", '
            f'connect_private_key: "{name}.key", enable_mtls: true, verify_name_on_connect: true'
        )
    text = text.replace(TCP_ENDPOINT, TCP_ENDPOINT.replace("tcp/", "tls/"))
    return text.replace(TRANSPORT, f"{TRANSPORT}\n    link: {{ tls: {{ {settings} }} }},", 1)


def make_certificates(folder: Path, authority: str = CA) -> None:
    """``<authority>.pem``/``.key`` (a certificate authority of its own), the router's certificate for
    ROUTER_NAMES, and a client certificate per role, each signed by that authority (EC P-256)."""
    if shutil.which("openssl") is None:
        raise InputError("--tls", "needs the openssl program (Debian: apt-get install openssl)")
    _openssl(
        folder,
        *("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"),
        *("-keyout", f"{authority}.key", "-out", f"{authority}.pem", "-days", str(DAYS)),
        *("-subj", f"/CN=fume bench {authority}", "-addext", "basicConstraints=critical,CA:TRUE"),
        *("-addext", "keyUsage=critical,keyCertSign,cRLSign"),
    )
    _sign(folder, authority, ROUTER, f"subjectAltName={ROUTER_NAMES}\nextendedKeyUsage=serverAuth\n")
    for role in ROLES:
        _sign(folder, authority, role, f"subjectAltName=DNS:{role}\nextendedKeyUsage=clientAuth\n")
    for key in folder.glob("*.key"):
        key.chmod(0o600)


def _sign(folder: Path, authority: str, name: str, extensions: str) -> None:
    _openssl(
        folder,
        *("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"),
        *("-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}"),
    )
    (folder / f"{name}.ext").write_text(extensions)
    _openssl(
        folder,
        *("x509", "-req", "-in", f"{name}.csr", "-CA", f"{authority}.pem", "-CAkey", f"{authority}.key"),
        *("-CAcreateserial", "-out", f"{name}.pem", "-days", str(DAYS), "-extfile", f"{name}.ext"),
    )
    for leftover in (f"{name}.csr", f"{name}.ext"):
        (folder / leftover).unlink()


def _openssl(folder: Path, *args: str) -> None:
    done = subprocess.run(["openssl", *args], cwd=folder, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise InputError(str(folder), f"openssl {args[0]} failed ({last})")
