"""The sample contract for truth, estimates, health and advice, over zenoh and into JSON Lines.

One JSON object per zenoh sample and per ``.jsonl`` line::

    {"name": "mass_kg", "value": 10450.0, "t_sim": 12.34, "t_wall": 1765432101.5, "seq": 17}

``t_sim`` is simulation time for truth; for an estimate it is the timestamp of the newest frame it
used. Optional keys: ``t_ref`` (the instant an estimate describes, in the same time base as
``t_sim``, when it lags the newest frame) and ``ci95`` (a ``[low, high]`` interval). ``seq`` counts per
stream name from 0, so a subscriber can count gaps. The JSON is standard (no ``NaN`` or ``Infinity``
tokens): a value not available is ``null``, and so is the open end of an unbounded interval.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import threading
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fume_hil.atomic import AtomicTextFile
from fume_hil.errors import InputError, OutputError, read_text
from fume_hil.secure_zenoh import PASSWORD_PLACEHOLDER

KINDS = ("truth", "estimate", "health", "advice", "security")
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENDPOINT = re.compile(r"[a-z][a-z0-9-]*/\S+")  # <protocol>/<address>, e.g. tcp/127.0.0.1:7447


@dataclass(frozen=True)
class Sample:
    name: str
    value: float
    t_sim: float
    t_wall: float
    seq: int
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        body: dict[str, Any] = {
            "name": self.name,
            "value": _finite_or_none(self.value),
            "t_sim": self.t_sim,
            "t_wall": self.t_wall,
            "seq": self.seq,
        }
        body.update({key: _finite_or_none_in(value) for key, value in self.extra.items()})
        # Standard JSON only: a value not available (NaN, an unbounded interval's end) is null.
        return json.dumps(body, separators=(",", ":"), allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Sample:
        body = json.loads(text)
        value = body.pop("value")
        interval = body.get("ci95")
        if isinstance(interval, list) and len(interval) == 2:
            low, high = interval
            body["ci95"] = [-math.inf if low is None else low, math.inf if high is None else high]
        return cls(
            name=body.pop("name"),
            value=math.nan if value is None else float(value),
            t_sim=float(body.pop("t_sim")),
            t_wall=float(body.pop("t_wall")),
            seq=int(body.pop("seq")),
            extra=body,
        )


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _finite_or_none_in(value: Any) -> Any:
    """``value`` with every non-finite float in it (in lists, tuples and dicts too) made None."""
    if isinstance(value, float):
        return _finite_or_none(value)
    if isinstance(value, list | tuple):
        return [_finite_or_none_in(item) for item in value]
    if isinstance(value, dict):
        return {key: _finite_or_none_in(item) for key, item in value.items()}
    return value


def key_for(vehicle_id: str, kind: str, name: str) -> str:
    if kind == "advice":
        return f"fume/{vehicle_id}/advice"
    return f"fume/{vehicle_id}/{kind}/{name}"


# --- zenoh ---------------------------------------------------------------------------------------


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "--zenoh-connect",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to connect to (repeatable; default {DEFAULT_ENDPOINT})",
    )
    group.add_argument(
        "--zenoh-listen", action="append", default=[], metavar="ENDPOINT", help="zenoh endpoint to listen on"
    )
    group.add_argument("--no-zenoh", action="store_true", help="publish nothing on zenoh")
    group.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="a zenoh JSON5 configuration (e.g. fume_hil/secure_zenoh/: access control and passwords); "
        "--zenoh-connect/--zenoh-listen replace its endpoints, multicast scouting stays off",
    )


def zenoh_config(listen: list[str] | tuple[str, ...] = (), connect: list[str] | tuple[str, ...] = ()) -> Any:
    """A peer configuration with explicit endpoints and multicast scouting off (nothing leaves loopback)."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return config


# The files a zenoh configuration names: read relative to it (zenoh would take the working directory).
TLS_FILES = (
    "root_ca_certificate",
    "listen_certificate",
    "listen_private_key",
    "connect_certificate",
    "connect_private_key",
)
FILE_KEYS = ("transport/auth/usrpwd/dictionary_file", *(f"transport/link/tls/{name}" for name in TLS_FILES))


def load_zenoh_config(path: Path) -> Any:
    """A zenoh configuration file, with multicast scouting turned off, and the files it names (the
    password dictionary, TLS certificates and keys) taken as relative to it and checked to exist."""
    import zenoh

    if not path.is_file():
        raise InputError(str(path), "no such zenoh configuration")
    try:
        config = zenoh.Config.from_file(str(path))
    except zenoh.ZError as err:
        raise InputError(str(path), f"not a zenoh configuration ({_one_line(err)})") from None
    config.insert_json5("scouting/multicast/enabled", "false")
    if json.loads(config.get_json("transport/auth/usrpwd/password")) == PASSWORD_PLACEHOLDER:
        # Still a working configuration on a bench, but anyone who has read this repository can log in.
        print(
            f"warning: {path}: the shipped placeholder password is in use; set each user's own "
            "(fume_hil/secure_zenoh/README.md)",
            file=sys.stderr,
        )
    for key in FILE_KEYS:
        named = json.loads(config.get_json(key))
        if not named:
            continue
        absolute = path.resolve().parent / named  # an absolute name stays as it is
        # zenoh names a missing dictionary when the session opens, but a client's missing certificate
        # only as "Unable to connect"
        if key.startswith("transport/link/tls/") and not absolute.is_file():
            raise InputError(str(path), f"{key}: no such file {str(absolute)!r}")
        config.insert_json5(key, json.dumps(str(absolute)))
    return config


def _one_line(err: Exception) -> str:
    """A zenoh error without its source location, on one line (JSON5 errors draw a caret)."""
    return " ".join(str(err).split(" at /")[0].split())


def open_session_from_args(args: argparse.Namespace) -> Any | None:
    if args.no_zenoh:
        return None
    import zenoh

    given = args.zenoh_connect or []
    for option, endpoints in (("--zenoh-connect", given), ("--zenoh-listen", args.zenoh_listen)):
        for endpoint in endpoints:
            if not ENDPOINT.fullmatch(endpoint):
                raise InputError(option, f"{endpoint!r} is not a zenoh endpoint (<protocol>/<address>)")
    if args.zenoh_config is None:
        connect = args.zenoh_connect if args.zenoh_connect is not None else [DEFAULT_ENDPOINT]
        try:
            return zenoh.open(zenoh_config(args.zenoh_listen, connect))
        except zenoh.ZError as err:
            raise InputError("zenoh", f"cannot open a session ({str(err).splitlines()[0]})") from None
    config = load_zenoh_config(args.zenoh_config)
    if args.zenoh_connect is not None:
        config.insert_json5("connect/endpoints", json.dumps(args.zenoh_connect))
    if args.zenoh_listen:
        config.insert_json5("listen/endpoints", json.dumps(args.zenoh_listen))
    try:
        return zenoh.open(config)
    except zenoh.ZError as err:
        raise InputError(str(args.zenoh_config), f"zenoh cannot open it ({_one_line(err)})") from None


class StreamPublisher:
    """Publishes samples of one kind for one vehicle, to zenoh and/or a JSON Lines file.

    When the file cannot be written (a full disk), ``on_output_error`` is told once and the samples go
    on to zenoh alone; without it the ``OutputError`` is raised (the run stops)."""

    def __init__(
        self,
        vehicle_id: str,
        kind: str,
        session: Any | None = None,
        jsonl: Path | None = None,
        on_output_error: Callable[[OutputError], None] | None = None,
    ):
        if kind not in KINDS:
            raise ValueError(f"unknown stream kind {kind!r}")
        self.vehicle_id = vehicle_id
        self.kind = kind
        self._session = session
        self._publishers: dict[str, Any] = {}
        self._seq: defaultdict[str, int] = defaultdict(int)
        self._file = AtomicTextFile(jsonl) if jsonl else None
        self._on_output_error = on_output_error
        self.published = 0

    @property
    def active(self) -> bool:
        """Whether samples go anywhere (a zenoh session or a file)."""
        return self._session is not None or self._file is not None

    def publish(self, name: str, value: float, t_sim: float, **extra: Any) -> Sample:
        sample = Sample(name, float(value), t_sim, time.time(), self._seq[name], extra)
        self._seq[name] += 1
        self.published += 1
        if self._session is None and self._file is None:
            return sample
        line = sample.to_json()
        if self._session is not None:
            publisher = self._publishers.get(name)
            if publisher is None:
                publisher = self._session.declare_publisher(key_for(self.vehicle_id, self.kind, name))
                self._publishers[name] = publisher
            publisher.put(line)
        if self._file is not None:
            self._to_file(self._file.write_line, line)
        return sample

    def _to_file(self, write: Callable[..., None], *line: str) -> None:
        try:
            write(*line)
        except OutputError as err:
            self._file = None
            if self._on_output_error is None:
                raise
            self._on_output_error(err)

    def close(self, complete: bool = True) -> None:
        """``complete=False``: the run failed, so the file is removed rather than put in place."""
        for publisher in self._publishers.values():
            publisher.undeclare()
        self._publishers.clear()
        if self._file is not None:
            if complete:
                self._to_file(self._file.close)
            else:
                self._file.discard()


class SequenceGaps:
    """Counts what each stream lost on the way, from its sequence numbers: a sample whose ``seq`` runs
    ahead of the one expected means the samples between never arrived; one that goes back means the
    publisher started again (its count restarts at 0) or a sample came twice or late."""

    def __init__(self) -> None:
        self._expected: dict[str, int] = {}
        self.missing: Counter[str] = Counter()  # samples lost, per stream
        self.gaps: Counter[str] = Counter()  # runs of lost samples, per stream
        self.restarts: Counter[str] = Counter()  # the sequence went back, per stream

    def observe(self, stream: str, seq: int) -> None:
        expected = self._expected.get(stream)
        if expected is not None and seq > expected:
            self.missing[stream] += seq - expected
            self.gaps[stream] += 1
        elif expected is not None and seq < expected:
            self.restarts[stream] += 1
        self._expected[stream] = seq + 1

    def report(self) -> dict[str, Any]:
        return {
            "missing_samples": sum(self.missing.values()),
            "gaps": sum(self.gaps.values()),
            "sequence_restarts": sum(self.restarts.values()),
            "missing_by_stream": dict(sorted(self.missing.items())),
        }


class StreamCollector:
    """Subscribes to ``fume/<vehicle>/**`` and keeps every sample, by kind and name (tests, the demo),
    counting the gaps in each stream's sequence; ``gaps`` may be carried over from an earlier collector
    (the same streams heard through a new session)."""

    def __init__(
        self,
        session: Any,
        vehicle_id: str = "*",
        on_sample: Callable[[str, Sample], None] | None = None,
        gaps: SequenceGaps | None = None,
    ):
        self._lock = threading.Lock()
        self._samples: defaultdict[tuple[str, str], list[Sample]] = defaultdict(list)
        self._on_sample = on_sample
        self.malformed = 0
        self.gaps = gaps if gaps is not None else SequenceGaps()
        self._subscriber = session.declare_subscriber(f"fume/{vehicle_id}/**", self._receive)

    def _receive(self, zsample: Any) -> None:
        parts = str(zsample.key_expr).split("/")
        kind = parts[2] if len(parts) > 2 else ""
        try:
            sample = Sample.from_json(zsample.payload.to_string())
        except (ValueError, KeyError, TypeError):
            with self._lock:
                self.malformed += 1
            return
        with self._lock:
            self._samples[(kind, sample.name)].append(sample)
            self.gaps.observe(f"{parts[1] if len(parts) > 1 else ''}/{kind}/{sample.name}", sample.seq)
        if self._on_sample is not None:
            self._on_sample(kind, sample)

    def samples(self, kind: str, name: str) -> list[Sample]:
        with self._lock:
            return list(self._samples[(kind, name)])

    def names(self, kind: str) -> list[str]:
        """The stream names of ``kind`` heard so far."""
        with self._lock:
            return sorted(name for (k, name), samples in self._samples.items() if k == kind and samples)

    def close(self) -> None:
        self._subscriber.undeclare()


def read_jsonl(path: Path) -> list[Sample]:
    """Samples of a JSON Lines stream file; raises InputError naming the file and line when malformed."""
    samples = []
    for number, line in enumerate(read_text(path, "stream file").splitlines(), 1):
        if not line.strip():
            continue
        try:
            samples.append(Sample.from_json(line))
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise InputError(f"{path}:{number}", f"not a stream sample ({err})") from None
    return samples
