"""The project's secure zenoh configuration against real rogue sessions, with the emulator and the agent
running through it as OS processes (``--zenoh-config``)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
import zenoh

from fume_hil.secure_zenoh import ROLES
from fume_hil.secure_zenoh.install import install, make_certificates
from fume_hil.streams import Sample, StreamCollector, load_zenoh_config, zenoh_config
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, Bench, free_tcp_port, running, wait_for

RUN_S = 12.0
# Each rogue's forged mass (the truck is over 9 t), and the keys it subscribes to. A session delivers a
# sample to all its matching subscribers, so a wide key is tried by a session of its own.
ROGUES = {
    "no credentials": (1001.0, ("fume/lmtv/truth/**", "fume/lmtv/estimate/**", "**")),
    "agent's credentials": (1002.0, ("fume/lmtv/truth/**", "fume/lmtv/estimate/**", "**")),
    "viewer's credentials": (1003.0, ("fume/lmtv/truth/**", "fume/lmtv/estimate/**")),
    "viewer's credentials, wide keys": (1004.0, ("**", "fume/**")),
}
FORGED = {mass for mass, _ in ROGUES.values()}


class _Node:
    """A session that counts what its subscriptions hear and can forge samples. Without credentials it
    is a peer, which keeps trying to connect (a client would fail to open at once)."""

    def __init__(
        self, endpoint: str, user: str | None = None, password: str | None = None, forged_mass_kg: float = 0.0
    ):
        self.forged_mass_kg = forged_mass_kg  # each rogue's own, so whatever gets through is traced to it
        config = zenoh_config(connect=[endpoint])
        config.insert_json5("mode", '"peer"' if user is None else '"client"')
        if user is not None:
            config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
        self.session = zenoh.open(config)
        self.heard: dict[str, int] = {}
        self._subscribers = []
        self._lock = threading.Lock()

    def listen(self, key: str) -> None:
        self.heard[key] = 0

        def count(zsample: zenoh.Sample) -> None:
            if Sample.from_json(zsample.payload.to_string()).value == self.forged_mass_kg:
                return  # its own forgery, delivered locally
            with self._lock:
                self.heard[key] += 1

        self._subscribers.append(self.session.declare_subscriber(key, count))

    def forge(self) -> None:
        for kind in ("truth", "estimate"):
            forged = Sample("mass_kg", self.forged_mass_kg, 1.0, time.time(), 0)
            self.session.put(f"fume/lmtv/{kind}/mass_kg", forged.to_json())

    def connected(self) -> bool:
        info = self.session.info
        return bool(list(info.routers_zid()) + list(info.peers_zid()))

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self.session.close()


def test_rogue_sessions_can_neither_publish_nor_subscribe_beyond_their_role(tmp_path):
    passwords = install(tmp_path)  # as a user installs the shipped files: a fresh password per role
    bench = Bench.private()
    router_config = load_zenoh_config(tmp_path / "router.json5")
    router_config.insert_json5("listen/endpoints", json.dumps([bench.zenoh_endpoint]))
    router = zenoh.open(router_config)
    collector = StreamCollector(router, "lmtv")
    nodes: dict[str, _Node] = {}
    try:
        # A client whose password is wrong is refused at once: the router closes the link.
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _Node(bench.zenoh_endpoint, "emulator", "guessed")
        for name, (forged_mass_kg, keys) in ROGUES.items():
            user = next((role for role in ROLES if name.startswith(role)), None)
            node = _Node(bench.zenoh_endpoint, user, passwords[user] if user else None, forged_mass_kg)
            for key in keys:
                node.listen(key)
            nodes[name] = node
        secure = ["--zenoh-config", None, "--zenoh-connect", bench.zenoh_endpoint]
        agent_args = ["run", "--vehicle", "lmtv", "--bus", bench.bus, "--quiet"]
        emulator_args = ["run", "--vehicle", "lmtv", "--bus", bench.bus, "--duration", str(RUN_S)]
        emulator_args += ["--realism", "ideal"]
        secure[1] = str(tmp_path / "agent.json5")
        with running("fume_agent.cli", [*agent_args, *secure], log=tmp_path / "agent.log") as agent:
            time.sleep(AGENT_READY_S)
            secure[1] = str(tmp_path / "emulator.json5")
            emulator_run = [*emulator_args, *secure, "--quiet"]
            with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log") as emulator:
                while emulator.poll() is None:
                    for node in nodes.values():
                        node.forge()
                    time.sleep(0.5)
                assert wait_for(emulator, 5) == 0, (tmp_path / "emulator.log").read_text()
            time.sleep(AGENT_DRAIN_S)
        assert agent.returncode == 0, (tmp_path / "agent.log").read_text()
        heard = {name: dict(node.heard) for name, node in nodes.items()}
        connected = {name: node.connected() for name, node in nodes.items()}
    finally:
        for node in nodes.values():
            node.close()
        collector.close()
        router.close()
    print(json.dumps({"heard": heard, "connected": connected}, indent=1))

    # The legitimate programs got through with their own passwords and files.
    truth = collector.samples("truth", "mass_kg")
    estimates = collector.samples("estimate", "mass_kg")
    assert len(truth) >= 5 * RUN_S and len(estimates) >= 10
    # Nobody but the emulator's user puts truth; estimates come from the agent's user only (whoever holds
    # its password is the agent, as far as a password can tell).
    assert not {sample.value for sample in truth} & FORGED
    assert {sample.value for sample in estimates} & FORGED == {ROGUES["agent's credentials"][0]}
    # Without valid credentials a node is not even connected, so it hears nothing.
    assert connected == {
        "no credentials": False,
        "agent's credentials": True,
        "viewer's credentials": True,
        "viewer's credentials, wide keys": True,
    }
    assert heard["no credentials"] == dict.fromkeys(heard["no credentials"], 0)
    # The agent's user may subscribe to nothing: not the truth, not even its own estimates.
    assert heard["agent's credentials"] == dict.fromkeys(heard["agent's credentials"], 0)
    # A viewer hears the streams it may read, and nothing through a key wider than its rules.
    viewer = heard["viewer's credentials"]
    assert viewer["fume/lmtv/truth/**"] >= 5 * RUN_S and viewer["fume/lmtv/estimate/**"] >= 10
    assert heard["viewer's credentials, wide keys"] == {"**": 0, "fume/**": 0}


def _client(config_file: Path, endpoint: str, **tls: str | None) -> zenoh.Session:
    """A session from a bench file, its endpoint replaced and its TLS settings changed as given."""
    config = load_zenoh_config(config_file)
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    for name, value in tls.items():
        config.insert_json5(f"transport/link/tls/{name}", json.dumps(value))
    return zenoh.open(config)


def test_a_tls_bench_admits_only_certificates_its_authority_signed(tmp_path):
    folder, rogue = tmp_path / "bench", tmp_path / "rogue"
    install(folder, tls=True)
    rogue.mkdir()
    make_certificates(rogue, authority="rogue")  # a whole authority of its own, with a "viewer" among it
    bench = Bench.private()
    endpoint = bench.zenoh_endpoint.replace("tcp/", "tls/")
    router_config = load_zenoh_config(folder / "router.json5")
    router_config.insert_json5("listen/endpoints", json.dumps([endpoint]))
    router = zenoh.open(router_config)
    collector = StreamCollector(router, "lmtv")
    try:
        viewer = folder / "viewer.json5"  # the viewer's password, known to each rogue
        refused = {
            "no certificate": dict(connect_certificate=None, connect_private_key=None),
            "another authority's certificate": dict(
                connect_certificate=str(rogue / "viewer.pem"), connect_private_key=str(rogue / "viewer.key")
            ),
        }
        for name, tls in refused.items():
            with pytest.raises(zenoh.ZError, match="Unable to connect"):
                _client(viewer, endpoint, **tls).close()
                pytest.fail(f"{name}: connected")
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _client(viewer, bench.zenoh_endpoint).close()  # plain TCP to the TLS port
        # A rogue router with its own authority's certificate: the bench's clients do not trust it.
        rogue_endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
        rogue_router = zenoh.Config.from_file(str(folder / "router.json5"))
        rogue_router.insert_json5("listen/endpoints", json.dumps([rogue_endpoint]))
        for name, file in (("root_ca_certificate", "rogue.pem"), ("listen_certificate", "router.pem")):
            rogue_router.insert_json5(f"transport/link/tls/{name}", json.dumps(str(rogue / file)))
        rogue_router.insert_json5(
            "transport/link/tls/listen_private_key", json.dumps(str(rogue / "router.key"))
        )
        rogue_router.insert_json5(
            "transport/auth/usrpwd/dictionary_file", json.dumps(str(folder / "credentials.txt"))
        )
        impostor = zenoh.open(rogue_router)
        try:
            with pytest.raises(zenoh.ZError, match="Unable to connect"):
                _client(folder / "agent.json5", rogue_endpoint).close()
        finally:
            impostor.close()
        # The bench's own programs, each with its file, password and certificate.
        secure = ["--zenoh-connect", endpoint, "--quiet"]
        agent_args = [
            "run",
            "--vehicle",
            "lmtv",
            "--bus",
            bench.bus,
            "--zenoh-config",
            str(folder / "agent.json5"),
        ]
        with running("fume_agent.cli", [*agent_args, *secure], log=tmp_path / "agent.log") as agent:
            time.sleep(AGENT_READY_S)
            emulator_args = ["run", "--vehicle", "lmtv", "--bus", bench.bus, "--duration", str(RUN_S / 2)]
            emulator_args += ["--realism", "ideal", "--zenoh-config", str(folder / "emulator.json5"), *secure]
            with running("emulator.cli", emulator_args, log=tmp_path / "emulator.log") as emulator:
                assert wait_for(emulator, 60) == 0, (tmp_path / "emulator.log").read_text()
            time.sleep(AGENT_DRAIN_S)
        assert agent.returncode == 0, (tmp_path / "agent.log").read_text()
        truth = collector.samples("truth", "mass_kg")
        estimates = collector.samples("estimate", "mass_kg")
    finally:
        collector.close()
        router.close()
    print(f"over TLS: {len(truth)} truth and {len(estimates)} estimate samples of mass")
    assert len(truth) >= 5 * RUN_S / 2 and len(estimates) >= 5
