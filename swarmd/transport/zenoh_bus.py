"""The live message bus over Eclipse Zenoh. With `swarmd.transport.session_config`,
which builds every process's `zenoh.Config`, the only module that imports zenoh.

Theory of operation
-------------------
Samples never run Python on Zenoh's threads: each subscriber has a bounded ring
channel (RING_SAMPLES, drop-oldest, in Rust), and a reader thread per subscriber
(`swarmd.transport.receiver`) screens each sample by key, size and MAC tag
(`swarmd.screen`) and queues what passes in a bounded FIFO per sender
(`swarmd.transport.inbox`); the daemon's single loop `wait`s and `drain`s. With the
GIL off Zenoh's one runtime thread, a flood no longer starves the link's keep-alives
(docs/security.md §4). A drone's link also refuses any message over
`session_config.RX_LIMIT_BYTES`.
Liveliness events come the same way, through a ring and a thread of their own.

Membership is Zenoh liveliness: each drone declares `keys.alive(mission, me)` and
subscribes to `keys.all_alive(mission)` with history, so tokens present before we
joined are reported too. A killed process's token goes at once (its TCP link closes);
a frozen or cut-off one goes when its link lease expires, so every node of a mission,
routers included, should run the short lease `session_config.zenoh_config` sets (1 s
by default).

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
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence

import zenoh

from swarmd.codec_fields import MAX_DRONES
from swarmd.core.messages import DroneId
from swarmd.core.reasons import Reason
from swarmd.errors import TransportError
from swarmd.screen import Screen
from swarmd.transport import keys
from swarmd.transport.inbox import Sample
from swarmd.transport.receiver import Receiver

DEFAULT_QUEUE_LIMIT = 65_536
DEFAULT_REJOIN_GRACE_S = 3.0
OPEN_RETRY_S = 0.2
REMOVAL_CONFIRM_S = 0.2  # wall: a token must stay gone this long to count as a departure
CLOSE_JOIN_S = 1.0  # wall: how long `close` waits for the reader threads to end
REMOTE = zenoh.Locality.REMOTE
RING_SAMPLES = 512  # per subscriber: what may wait between Zenoh and a reader thread
READ_BATCH = 256  # samples a reader takes from its ring per wake-up, at most
# Token events waiting for their reader. One lost would hide a departure (or an arrival)
# until the next event for that drone; an outsider churning tokens outside the roster
# fills the ring only while its reader is starved of CPU for the whole ring.
TOKEN_RING = 4096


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
