"""`--secure`'s pieces without a network: the CA, the certificates and the ACL."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from agents.network import secure
from agents.runtime.node import make_config
from swarm.mission.scenario import parse
from swarm.wire.keys import Keys

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = parse((ROOT / "launch" / "paper_3uav.toml").read_bytes(), "paper_3uav")


def test_pki_names_each_agent_and_keeps_keys_private(tmp_path: Path) -> None:
    files = secure.make_pki(tmp_path / "pki", "m", ["uav1", "s1"], ("127.0.0.1", "10.231.0.2"))
    ca = x509.load_pem_x509_certificate((tmp_path / "pki" / "ca.pem").read_bytes())
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for ident, f in files.items():
        cert = x509.load_pem_x509_certificate(f.cert.read_bytes())
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == ident
        assert cert.issuer == ca.subject
        pub = ca.public_key()
        assert isinstance(pub, ec.EllipticCurvePublicKey)
        cert.verify_directly_issued_by(ca)
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        ips = set(san.get_values_for_type(x509.IPAddress))
        assert ips == {ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("10.231.0.2")}
        assert f.key.stat().st_mode & 0o777 == 0o600
    assert (tmp_path / "pki" / "ca.key").stat().st_mode & 0o777 == 0o600
    assert (tmp_path / "pki").stat().st_mode & 0o777 == 0o700


def test_acl_gives_each_cn_only_its_own_keys() -> None:
    keys = Keys("m")
    acl = secure.acl(SCENARIO, keys)
    own = {r["id"]: r for r in acl["rules"] if r["id"].startswith("own_")}
    assert own["own_s1"]["key_exprs"] == [
        "sar/m/survivor/s1/**",
        "sar/m/event/s1",
        "sar/m/@alive/survivor/s1",
        # What an advanced publisher holds and answers on (`**` skips `@` chunks).
        "sar/m/survivor/s1/**/@adv/**",
        "sar/m/event/s1/@adv/**",
        "sar/m/@alive/survivor/s1/@adv/**",
    ]
    assert "sar/m/state/uav2" in own["own_uav2"]["key_exprs"]
    # Drop reports are allowed for the agents that send them, on their own key only.
    assert "sar/m/dropped/uav2" in own["own_uav2"]["key_exprs"]
    assert "sar/m/dropped/obs1" in own["own_obs1"]["key_exprs"]
    assert "sar/m/dropped/recorder" in own["own_recorder"]["key_exprs"]
    assert not any(
        "dropped/uav2" in k for r in own.values() if r["id"] != "own_uav2" for k in r["key_exprs"]
    )
    assert own["own_launcher"]["key_exprs"][:2] == ["sar/m/event/launcher", "sar/m/control/start"]
    # A router forwards whatever the other routers let in.
    assert own["own_router2"]["key_exprs"][:2] == ["sar/m/**", "sar/m/@alive/**"]
    assert all(r["flows"] == ["ingress"] for r in own.values())
    # Nobody but obs1 may put on obs1's alert key.
    holders = [r for r in own.values() if any("observer/obs1" in k for k in r["key_exprs"])]
    assert [r["id"] for r in holders] == ["own_obs1"]
    clients = [r for r in own.values() if not r["id"].startswith("own_router")]
    assert not any(k.startswith("sar/m/**") for r in clients for k in r["key_exprs"])
    assert acl["default_permission"] == "deny"
    members = next(s for s in acl["subjects"] if s["id"] == "members")["cert_common_names"]
    assert set(members) == {"uav1", "uav2", "uav3", "s1", "s2", "s3", "obs1", "obs2"} | {
        "recorder",
        "launcher",
        *(f"router{k}" for k in range(1, secure.MAX_ROUTERS + 1)),
    }


def test_zenoh_takes_the_tls_and_acl_sections(tmp_path: Path) -> None:
    files = secure.make_pki(tmp_path, "m", ["uav1"])["uav1"]
    conf = make_config(
        ["tls/127.0.0.1:7447"],
        [],
        mode="router",
        tls=secure.tls_settings(files),
        access_control=secure.acl(SCENARIO, Keys("m")),
    )
    text = str(conf)
    assert "enable_mtls" in text and "cert_common_names" in text
