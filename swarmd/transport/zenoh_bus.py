"""The live message bus over Eclipse Zenoh: the only module that imports zenoh.

Theory of operation
-------------------
Samples never run Python on Zenoh's threads: each subscriber has a bounded ring
channel (RING_SAMPLES, drop-oldest, in Rust), and a reader thread per subscriber
(`swarmd.transport.receiver`) screens each sample by key, size and MAC tag
(`swarmd.screen`) and queues what passes in a bounded FIFO per sender
(`swarmd.transport.inbox`); the daemon's single loop `wait`s and `drain`s. With the
GIL off Zenoh's one runtime thread, a flood no longer starves the link's keep-alives
(docs/security.md §4). A drone's link also refuses any message over RX_LIMIT_BYTES.
Liveliness events come the same way, through a ring and a thread of their own.

Membership is Zenoh liveliness: each drone declares `keys.alive(mission, me)` and
subscribes to `keys.all_alive(mission)` with history, so tokens present before we
joined are reported too. A killed process's token goes at once (its TCP link closes);
a frozen or cut-off one goes when its link lease expires, so every node of a mission,
routers included, should run the short lease `zenoh_config` sets (1 s by default).

In client mode the router is our only link. When it is lost every remote token
vanishes at once, which says nothing about the drones, only about us; so while no
router is connected `alive()` keeps the last view, and for `rejoin_grace_s` after
reconnecting it only adds drones (they re-declare one by one as they reconnect).
In peer mode a lost peer is a lost peer, and the view follows the tokens. In both
modes a departure counts once the token has stayed gone for REMOVAL_CONFIRM_S (0.2 s):
when the router goes, remote tokens can vanish a moment before the session notices.

`close()` undeclares the subscribers and the token, then closes the session: with
callback subscribers left declared, a process can hang on exit and keep its token.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from swarmd.codec_fields import MAX_DRONES
from swarmd.core.messages import DroneId
from swarmd.core.reasons import Reason
from swarmd.errors import ConfigError, TransportError
from swarmd.screen import Screen
from swarmd.transport import keys, tls
from swarmd.transport.inbox import Sample
from swarmd.transport.receiver import Receiver

DEFAULT_LEASE_S = 1.0
DEFAULT_QUEUE_LIMIT = 65_536
DEFAULT_REJOIN_GRACE_S = 3.0
OPEN_RETRY_S = 0.2
REMOVAL_CONFIRM_S = 0.2  # wall: a token must stay gone this long to count as a departure
CLOSE_JOIN_S = 1.0  # wall: how long `close` waits for the reader threads to end
REMOTE = zenoh.Locality.REMOTE
MODES = ("client", "peer", "router")
# Reconnect to a restarted router quickly (zenoh's default starts at 1 s, up to 4 s).
RECONNECT_RETRY = "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}"
# A protocol phase is a burst: every drone's message to every drone at once, ~100 kB per
# link at N = 100. zenoh's default data queue (2 batches) drops whatever does not fit
# after waiting 1 ms, and a receiver busy on a loaded core falls that far behind: at
# N = 100 a third of the authenticated fan-in rounds lost messages. Queue more, wait longer.
TX_DATA_QUEUE_BATCHES = 16
WAIT_BEFORE_DROP_US = 50_000
# zenoh runs five thread pools (rx with two workers, tx, net, acc, app); a drone has one
# link, and every hand-off between them is a context switch per burst. With a hundred
# processes on two cores those cost more than the parallelism gains: one thread for all
# of them cut the N = 100 reveal window by about a third (docs/figures.md, "One Zenoh
# thread per process"). A ZENOH_RUNTIME already in the environment wins. A router keeps
# zenoh's own pools (DEFAULT_RUNTIME): it has a link per process, and with one thread
# a link gone dark or a flood on one stalls routing for every drone.
RUNTIME_ENV = "ZENOH_RUNTIME"
ONE_THREAD_RUNTIME = (
    "(rx: (handover: app), tx: (handover: app), net: (handover: app), acc: (handover: app))"
)
DEFAULT_RUNTIME = "()"
# A drone's link: batches of at most 16 KiB (the peer's side is negotiated down to it),
# and a message reassembled from fragments is dropped past 16 KiB, so no sample a
# drone holds is larger. The largest frame is 10,752 bytes (codec: an Evidence, 256 tags).
RX_LIMIT_BYTES = 16 * 1024
# A udp/ link has no retransmission: zenoh's reliable channel is only as reliable as its
# link, and a datagram is lost whole. A batch larger than one Ethernet frame leaves as
# IP fragments, any one of which loses the datagram and every message batched in it (at
# 5 % loss per packet, 46 % of 16 KiB batches). So a drone on udp/ sends batches that fit
# one frame, and the router's side of the link is negotiated down to it; zenoh fragments
# a larger message itself. 1400: a 1500-byte MTU less IPv6 and UDP headers, and a tunnel's.
UDP_BATCH_BYTES = 1400
RING_SAMPLES = 512  # per subscriber: what may wait between Zenoh and a reader thread
READ_BATCH = 256  # samples a reader takes from its ring per wake-up, at most
# Token events waiting for their reader. One lost would hide a departure (or an arrival)
# until the next event for that drone; an outsider churning tokens outside the roster
# fills the ring only while its reader is starved of CPU for the whole ring.
TOKEN_RING = 4096


def zenoh_config(
    mode: str,
    *,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: Path | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    multicast: bool | None = None,
    tls_files: tls.TLSFiles | None = None,
    access_control: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh.Config for one geoswarm node.

    With `tls_files` every endpoint is a `tls/` one (`tcp/` is rewritten, others are
    refused) and the links use mutual TLS from those files (`swarmd.transport.tls`);
    `access_control` is a router's ACL (`swarmd.transport.acl.router_acl`). A drone
    with a `udp/` endpoint sends batches of one datagram each (UDP_BATCH_BYTES).

    Precedence: `config_file` (JSON5, e.g. with TLS or user-password authentication)
    is loaded first and passed through untouched. Each of our settings (mode, connect
    and listen endpoints, multicast scouting, link lease, reconnect period) is then
    applied only where the file leaves that key at zenoh's built-in default, so a key
    the file sets always wins over a flag. (A file that sets a key to exactly zenoh's
    default value cannot be told apart from one that leaves it out.)
    Empty `connect`/`listen` and `multicast=None` mean "no opinion".
    """
    if mode not in MODES:
        raise ConfigError(f"zenoh mode must be one of {', '.join(MODES)}, not {mode!r}")
    _choose_runtime(mode)
    if not lease_s > 0:
        raise ConfigError(f"lease must be positive, got {lease_s}")
    for endpoint in (*connect, *listen):
        _check_endpoint(endpoint)
    udp = any(_is_udp(e) for e in (*connect, *listen))
    if tls_files is not None:
        connect, listen = _tls_endpoints(connect), _tls_endpoints(listen)
        # A scouted router is dialled on whatever locator it announces, tcp/ included:
        # under TLS only the endpoints we were given count.
        multicast = False if multicast is None else multicast
    config = _load(config_file)
    default = zenoh.Config()
    ours: dict[str, Any] = {
        "mode": mode,
        "transport/link/tx/lease": round(lease_s * 1000),
        "connect/retry": RECONNECT_RETRY,
        "transport/link/tx/queue/size/data": TX_DATA_QUEUE_BATCHES,
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop": WAIT_BEFORE_DROP_US,
    }
    ours |= _link_limits(mode, udp=udp)
    if connect:
        ours["connect/endpoints"] = list(connect)
    if listen:
        ours["listen/endpoints"] = list(listen)
    if multicast is not None:
        ours["scouting/multicast/enabled"] = multicast
    if tls_files is not None:
        serves = bool(listen) or mode == "router"
        ours |= tls.settings(tls_files, listen=serves, connect=bool(connect))
        ours["transport/link/tls/close_link_on_expiration"] = True
        if not listen:  # zenoh's default listener for a peer or router would be plain tcp
            ours["listen/endpoints"] = []
    if access_control is not None:
        ours["access_control"] = dict(access_control)
    for key, value in ours.items():
        if config.get_json(key) == default.get_json(key):
            text = value if isinstance(value, str) and value.startswith("{") else json.dumps(value)
            _insert(config, key, text)
    return config


def tls_client_config(
    ca: Path,
    cert: Path | None,
    key: Path | None,
    connect: Sequence[str],
    *,
    check: bool = True,
) -> zenoh.Config:
    """A client config that dials `connect` over TLS, trusting CA certificate `ca` and
    presenting `cert`/`key` (None, None: no certificate, as an outsider would).

    With `check` the files are checked first (`swarmd.transport.tls.check`: ConfigError
    for an unreadable, exposed or expired file); `check=False` passes any files to zenoh
    untouched, for attacks that try a stolen or foreign certificate."""
    files = tls.TLSFiles(ca, cert, key)
    if check:
        tls.check(files)
    return zenoh_config("client", connect=connect, multicast=False, tls_files=files)


ZenohConfig = zenoh.Config  # for modules that pass configs along without importing zenoh


@contextlib.contextmanager
def router_session(config: zenoh.Config) -> Iterator[list[str]]:
    """Run a router session while the block runs; yields its listen endpoints.

    Raises TransportError if it cannot start (e.g. the port is taken)."""
    try:
        session = zenoh.open(config)
    except zenoh.ZError as err:
        raise TransportError(f"cannot start the router: {err}") from None
    try:
        endpoints = json.loads(config.get_json("listen/endpoints"))
        if isinstance(endpoints, dict):  # zenoh's per-mode default
            endpoints = endpoints.get("router", [])
        yield [str(e) for e in endpoints]
    finally:
        session.close()  # type: ignore[no-untyped-call]


@contextlib.contextmanager
def publisher_session(config: zenoh.Config) -> Iterator[Callable[[str, bytes], None]]:
    """A session that only publishes (no token, no subscriber), while the block runs;
    yields `put(key, payload)`. For processes that are not drones, such as the GNSS
    emitters of `swarm-adversary emitter`. Raises TransportError if it cannot open."""
    try:
        session = zenoh.open(config)
    except zenoh.ZError as err:
        raise TransportError(f"cannot open a zenoh session: {err}") from None

    def put(key: str, payload: bytes) -> None:
        try:
            session.put(key, payload)
        except zenoh.ZError as err:
            raise TransportError(f"publish on {key}: {err}") from None

    try:
        yield put
    finally:
        session.close()  # type: ignore[no-untyped-call]


def _choose_runtime(mode: str) -> None:
    """Zenoh's thread pools for this process (read once, when its first session
    starts): one thread for a drone, zenoh's own for a router, unless the environment
    already names one. A router does not keep the one-thread value a launcher set for
    itself and passed on in the environment."""
    if mode != "router":
        os.environ.setdefault(RUNTIME_ENV, ONE_THREAD_RUNTIME)
    elif os.environ.get(RUNTIME_ENV, ONE_THREAD_RUNTIME) == ONE_THREAD_RUNTIME:
        os.environ[RUNTIME_ENV] = DEFAULT_RUNTIME


def _link_limits(mode: str, *, udp: bool) -> dict[str, Any]:
    """The largest message a non-router's link takes in (RX_LIMIT_BYTES), and its
    batches: one datagram per Ethernet frame on a udp/ link (UDP_BATCH_BYTES)."""
    if mode == "router":
        return {}
    return {
        "transport/link/tx/batch_size": UDP_BATCH_BYTES if udp else RX_LIMIT_BYTES,
        "transport/link/rx/max_message_size": RX_LIMIT_BYTES,
    }


def _load(config_file: Path | None) -> zenoh.Config:
    if config_file is None:
        return zenoh.Config()
    if not config_file.is_file():
        raise ConfigError(f"--zenoh-config {config_file}: no such file")
    try:
        return zenoh.Config.from_file(str(config_file))
    except zenoh.ZError as err:
        raise ConfigError(f"--zenoh-config {config_file}: {err}") from None


def _check_endpoint(endpoint: str) -> None:
    """Refuse an endpoint without a protocol in our words; zenoh's error quotes its sources."""
    protocol, _, address = endpoint.partition("/")
    if not protocol.replace("-", "").isalnum() or not address:  # unixsock-stream/... too
        raise ConfigError(
            f"endpoint {endpoint!r} must be <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
        )


def _is_udp(endpoint: str) -> bool:
    return endpoint.partition("/")[0] == "udp"


def _tls_endpoints(endpoints: Sequence[str]) -> list[str]:
    """Each endpoint as a tls/ one (`tls.endpoint`); a udp/ one cannot carry TLS."""
    if any(_is_udp(e) for e in endpoints):
        raise ConfigError("a udp/ link cannot carry TLS (zenoh's TLS runs over TCP)")
    return [tls.endpoint(e) for e in endpoints]


def _insert(config: zenoh.Config, key: str, json5: str) -> None:
    try:
        config.insert_json5(key, json5)
    except zenoh.ZError as err:
        raise ConfigError(f"zenoh config {key} = {json5}: {err}") from None


class ZenohBus:
    """`swarmd.transport.base.Bus` over one Zenoh session, for drone `me`."""

    def __init__(
        self,
        session: zenoh.Session,
        mission: str,
        me: DroneId,
        subscriptions: Sequence[str],
        *,
        client_mode: bool,
        queue_limit: int = DEFAULT_QUEUE_LIMIT,
        rejoin_grace_s: float = DEFAULT_REJOIN_GRACE_S,
        screen: Screen | None = None,
    ) -> None:
        self.session, self.mission, self.me = session, mission, me
        self.client_mode, self.rejoin_grace_s = client_mode, rejoin_grace_s
        # Without a screen (tests, benchmarks): one queue of `queue_limit` samples.
        self.receiver = Receiver(screen, queue_limit)
        self._roster = MAX_DRONES if screen is None else screen.roster  # tokens we track
        self._lock = threading.Lock()
        self._ready = self.receiver.ready
        self._present: set[DroneId] = set()
        self._view: frozenset[DroneId] = frozenset({me})
        self._holding = False
        self._grace_until = 0.0
        self._absent_since: dict[DroneId, float] = {}
        self._token_events = 0  # bumped by every token callback
        self._view_events = -1  # the count `_view` was last worked out from
        self._closed = False
        self._tokens = session.liveliness().declare_subscriber(
            keys.all_alive(mission), zenoh.handlers.RingChannel(TOKEN_RING), history=True
        )
        self._token_reader = threading.Thread(
            target=self._watch_tokens, args=(_batches(self._tokens.handler),), daemon=True
        )
        self._token_reader.start()
        self._subscribers = [
            session.declare_subscriber(
                k, zenoh.handlers.RingChannel(RING_SAMPLES), allowed_origin=REMOTE
            )
            for k in subscriptions
        ]
        for subscriber in self._subscribers:
            self.receiver.start(_reader(subscriber.handler), zenoh.ZError)
        # Last: peers (and the launcher) take our token as "up", so everything else,
        # including the caller's signal handlers, should be in place by the time they see it.
        self._token = session.liveliness().declare_token(keys.alive(mission, me))

    @classmethod
    def open(
        cls,
        config: zenoh.Config,
        mission: str,
        me: DroneId,
        subscriptions: Sequence[str],
        *,
        open_timeout_s: float = 10.0,
        queue_limit: int = DEFAULT_QUEUE_LIMIT,
        screen: Screen | None = None,
    ) -> ZenohBus:
        """Open a session (retrying until `open_timeout_s`, wall) and declare everything.

        Raises TransportError if no session could be opened (e.g. no router reachable)."""
        deadline = time.monotonic() + open_timeout_s
        while True:
            try:
                session = zenoh.open(config)
                break
            except zenoh.ZError as err:
                if time.monotonic() >= deadline:
                    raise TransportError(f"cannot open a zenoh session: {err}") from None
                time.sleep(OPEN_RETRY_S)  # not in a callback: the loop has not started yet
        try:
            client = json.loads(config.get_json("mode")) == "client"
            return cls(
                session,
                mission,
                me,
                subscriptions,
                client_mode=client,
                queue_limit=queue_limit,
                screen=screen,
            )
        except BaseException:
            session.close()  # type: ignore[no-untyped-call]
            raise

    # ---- liveliness: a reader thread, like the samples' ------------------------------------

    def _watch_tokens(self, recv: Callable[[], list[zenoh.Sample]]) -> None:
        """Apply token events until the subscriber is undeclared. Each is a roster
        member's PUT or DELETE; any other id is ignored, so the set stays bounded
        whatever an outsider declares."""
        while True:
            try:
                batch = recv()
            except zenoh.ZError:
                return
            for sample in batch:
                self._on_token(sample)

    def _on_token(self, sample: zenoh.Sample) -> None:
        drone = keys.drone_of_alive_key(str(sample.key_expr))
        if drone is None or drone >= self._roster:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._present.add(drone)
            else:
                self._present.discard(drone)
            self._token_events += 1
        self._ready.set()

    # ---- the Bus protocol ---------------------------------------------------------------

    def publish(self, key: str, payload: bytes, to: DroneId | None = None) -> None:
        """Put `payload` on `key` (congestion control DROP: never blocks); every
        subscriber gets it, whatever `to` asks (see `Bus.publish`)."""
        try:
            self.session.put(key, payload)
        except zenoh.ZError as err:
            raise TransportError(f"publish on {key}: {err}") from None

    def drain(self) -> list[tuple[str, bytes]]:
        return self.receiver.drain()

    def pending(self) -> list[tuple[str, bytes]]:
        """What the next `drain` would return so far, left queued (for tests)."""
        return self.receiver.inbox.peek()

    def wait(self, timeout_s: float) -> None:
        self._ready.wait(max(0.0, timeout_s))
        self._ready.clear()  # before the drain that follows, so no arrival is missed

    def quiet(self, prefixes: tuple[str, ...]) -> None:
        self.receiver.quiet = prefixes  # one reference swap: the readers read it unlocked

    @property
    def overflow(self) -> int:
        """Samples dropped for want of room in their sender's queue."""
        return sum(self.receiver.dropped().values())

    @property
    def dropped(self) -> Counter[str]:
        """Samples dropped for want of room, by source (`swarmd.screen.Source`)."""
        return self.receiver.dropped()

    @property
    def outsiders(self) -> Counter[Reason]:
        """Samples the screen refused (their senders unauthenticated), by reason."""
        return self.receiver.refused()

    def alive(self) -> frozenset[DroneId]:
        now = time.monotonic()
        # The daemon asks on every turn of its loop. With no token news since the view
        # was worked out and nothing pending (a departure to confirm, a held view, a
        # grace period), the answer is the same view; working it out again costs 8 µs
        # at n = 100. A lost router always shows as token news: its tokens vanish.
        if (
            self._view_events == self._token_events
            and not self._absent_since
            and not self._holding
            and now >= self._grace_until
        ):
            return self._view
        with self._lock:
            present = frozenset(self._present) | {self.me}
            events = self._token_events
        if self.client_mode and not self.session.info.routers_zid():
            self._holding = True  # no router: we know nothing new about the others
            return self._view
        if self._holding:
            self._holding, self._grace_until = False, now + self.rejoin_grace_s
        for drone in self._view - present:
            self._absent_since.setdefault(drone, now)
        for drone in present:
            self._absent_since.pop(drone, None)
        if now < self._grace_until:
            self._view = self._view | present
            return self._view
        # A departure counts once it has lasted REMOVAL_CONFIRM_S: when the router goes,
        # tokens can vanish a moment before the session reports the router gone.
        kept = {d for d in self._view - present if now - self._absent_since[d] < REMOVAL_CONFIRM_S}
        self._view = present | kept
        for drone in [d for d in self._absent_since if d not in self._view]:
            del self._absent_since[drone]  # gone for good: nothing left to confirm
        self._view_events = events
        return self._view

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        # ZError: already gone with the session, nothing left to release.
        with contextlib.suppress(zenoh.ZError):
            self._tokens.undeclare()  # type: ignore[no-untyped-call]
        for subscriber in self._subscribers:
            with contextlib.suppress(zenoh.ZError):
                subscriber.undeclare()  # type: ignore[no-untyped-call]
        with contextlib.suppress(zenoh.ZError):
            self._token.undeclare()  # type: ignore[no-untyped-call]
        self.session.close()  # type: ignore[no-untyped-call]
        self.receiver.join(CLOSE_JOIN_S)  # their channels closed with the subscribers
        self._token_reader.join(CLOSE_JOIN_S)

    @property
    def connected(self) -> bool:
        """Whether this session has at least one router or peer link right now."""
        info = self.session.info
        return bool(info.routers_zid() or info.peers_zid())


def _reader(handler: zenoh.handlers.Handler[zenoh.Sample]) -> Callable[[], list[Sample]]:
    """A blocking read of every (key, payload) waiting in a subscriber's channel, at
    least one (`recv` blocks with the GIL released; `try_recv` then takes the rest
    without a hand-off each); it raises zenoh.ZError once the subscriber is undeclared."""
    take = _batches(handler)
    return lambda: [(str(s.key_expr), s.payload.to_bytes()) for s in take()]


def _batches(handler: zenoh.handlers.Handler[zenoh.Sample]) -> Callable[[], list[zenoh.Sample]]:
    """`_reader`'s batches of samples as they are."""

    def recv() -> list[zenoh.Sample]:
        batch = [handler.recv()]
        while len(batch) < READ_BATCH and (more := handler.try_recv()) is not None:
            batch.append(more)
        return batch

    return recv
