"""`swarm launch --secure`: a per-mission CA, one certificate per agent, mutual TLS and an ACL.

The launcher makes a fresh CA for each run and signs one certificate per agent
with the agent id as its common name (keys are written 0600), routers included.
Every link, client to router and router to router, is TLS with client
certificates required (`enable_mtls`), so a process without a certificate from
this CA cannot connect at all. On top of that, each router runs Zenoh access
control keyed on the certificate CN of the link's other end: a client may put
only under its own keys (a UAV under `uav/<id>/**`, a survivor under
`survivor/<id>/**`, ...), so a stolen survivor certificate cannot send alerts.
Every client's first hop is a router, so the CN checked is always the sender's.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from agents.launch.topology import router_ids
from schemas.scenario import Scenario
from swarm.wire.keys import Keys

VALID_DAYS = 7
LAUNCHER = "launcher"
# CNs the ACL lets route: a mission runs at most this many routers.
MAX_ROUTERS = 8


@dataclass(frozen=True)
class TlsFiles:
    """What one agent needs for mutual TLS: the mission CA and its own certificate and key."""

    ca: Path
    cert: Path
    key: Path

    @classmethod
    def in_dir(cls, folder: Path, ident: str) -> TlsFiles:
        files = cls(folder / "ca.pem", folder / f"{ident}.pem", folder / f"{ident}.key")
        for p in (files.ca, files.cert, files.key):
            if not p.is_file():
                raise FileNotFoundError(f"--tls {folder}: no {p.name}")
        return files


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _usage(ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def make_ca(folder: Path, mission: str) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    """A self-signed CA for one mission run: `ca.pem`, and `ca.key` (0600)."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name(
        [
            x509.NameAttribute(NameOID.COMMON_NAME, f"{mission} mission CA"),
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "sar-swarm"),
        ]
    )
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - datetime.timedelta(minutes=5))
        .not_valid_after(_now() + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    (folder / "ca.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(folder / "ca.key", key)
    return cert, key


def make_cert(
    folder: Path,
    ident: str,
    ca_cert: x509.Certificate,
    ca_key: ec.EllipticCurvePrivateKey,
    hosts: tuple[str, ...] = ("127.0.0.1",),
) -> TlsFiles:
    """`<ident>.pem` with CN = ident (server and client use), and `<ident>.key` (0600)."""
    key = ec.generate_private_key(ec.SECP256R1())
    san: list[x509.GeneralName] = [x509.DNSName("localhost")]
    san += [x509.IPAddress(ipaddress.ip_address(h)) for h in hosts]
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, ident)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - datetime.timedelta(minutes=5))
        .not_valid_after(_now() + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(san), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    (folder / f"{ident}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(folder / f"{ident}.key", key)
    return TlsFiles(folder / "ca.pem", folder / f"{ident}.pem", folder / f"{ident}.key")


def make_pki(
    folder: Path, mission: str, idents: list[str], hosts: tuple[str, ...] = ("127.0.0.1",)
) -> dict[str, TlsFiles]:
    """A fresh CA and one certificate per agent id (valid for `hosts`), all in `folder`."""
    ca_cert, ca_key = make_ca(folder, mission)
    return {ident: make_cert(folder, ident, ca_cert, ca_key, hosts) for ident in idents}


def mission_ids(scenario: Scenario) -> list[str]:
    """Every id that may hold a certificate of a mission: the routers the ACL lets route,
    every agent of the scenario, the recorder and the launcher (what `swarm pki` signs)."""
    roster = [u.id for u in scenario.uavs] + [v.id for v in scenario.survivors]
    roster += [o.id for o in scenario.observers]
    return [*router_ids(MAX_ROUTERS), *roster, "recorder", LAUNCHER]


def load_pki(folder: Path, idents: list[str]) -> dict[str, TlsFiles]:
    """The certificates of `idents` in a folder made beforehand (FileNotFoundError names
    the first one missing)."""
    return {ident: TlsFiles.in_dir(folder, ident) for ident in idents}


def own_keys(scenario: Scenario, keys: Keys) -> dict[str, list[str]]:
    """Per certificate CN, the keys its holder may put on (and reply or hold a token on)."""
    p = keys.prefix
    out: dict[str, list[str]] = {}
    for kind, ids in (
        ("uav", [u.id for u in scenario.uavs]),
        ("survivor", [v.id for v in scenario.survivors]),
        ("observer", [o.id for o in scenario.observers]),
    ):
        for ident in ids:
            out[ident] = [
                f"{p}/{kind}/{ident}/**",
                keys.event(ident),
                keys.alive(kind, ident),
            ]
            if kind in ("uav", "observer"):  # the agents that report refused payloads
                out[ident].append(keys.dropped(ident))
            if kind == "uav":
                out[ident].append(keys.state(ident))
    out["recorder"] = [
        keys.event("recorder"),
        keys.dropped("recorder"),
        keys.alive("recorder", "recorder"),
    ]
    out[LAUNCHER] = [keys.event(LAUNCHER), keys.start, keys.fault]
    # A durable topic's publisher holds a token, answers history queries and says how far
    # it has got under `<key>/@adv/...`, which `**` does not match.
    out = {ident: [*exprs, *(f"{e}/@adv/**" for e in exprs)] for ident, exprs in out.items()}
    # A router forwards what other routers' clients said: those routers checked it.
    for ident in router_ids(MAX_ROUTERS):
        out[ident] = [*_mission(keys), keys.alive("router", ident)]
    return out


def _mission(keys: Keys) -> list[str]:
    return [keys.all, keys.all_alive, f"{keys.prefix}/**/@adv/**"]


def acl(scenario: Scenario, keys: Keys) -> dict[str, Any]:
    """Zenoh `access_control` for a router: deny by default; mission CNs may declare and ask
    anything in the mission, and put, reply and hold tokens only on their own keys.

    It runs at the routers, on each client's first hop, keyed on the CN of the
    client certificate: a client's messages reach others only through a router.
    """
    mission = _mission(keys)
    owners = own_keys(scenario, keys)
    rules: list[dict[str, Any]] = [
        {
            "id": "interest",
            "messages": [
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "declare_queryable",
                "query",
                "liveliness_query",
            ],
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": mission,
        },
        {
            "id": "send",
            "messages": ["put", "delete", "reply", "liveliness_token"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": mission,
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": "members", "cert_common_names": sorted(owners)}]
    policies: list[dict[str, Any]] = [{"rules": ["interest", "send"], "subjects": ["members"]}]
    for ident, exprs in sorted(owners.items()):
        rules.append(
            {
                "id": f"own_{ident}",
                "messages": ["put", "delete", "reply", "liveliness_token"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": exprs,
            }
        )
        subjects.append({"id": f"cn_{ident}", "cert_common_names": [ident]})
        policies.append({"rules": [f"own_{ident}"], "subjects": [f"cn_{ident}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def tls_settings(files: TlsFiles) -> dict[str, Any]:
    """The `transport/link/tls` section: our certificate on both sides, the peer's required."""
    return {
        "root_ca_certificate": str(files.ca),
        "listen_certificate": str(files.cert),
        "listen_private_key": str(files.key),
        "connect_certificate": str(files.cert),
        "connect_private_key": str(files.key),
        "enable_mtls": True,
        # Connectors also trust the public web roots; checking the name keeps those out.
        "verify_name_on_connect": True,
    }
