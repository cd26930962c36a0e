"""Link degradation inside a container: kernel netem, or a userspace stand-in for it.

    python3 -m launcher.deploy.netem apply    --delay-ms D --jitter-ms J --loss-pct L
    python3 -m launcher.deploy.netem emulate  --delay-ms D --jitter-ms J --loss-pct L
    python3 -m launcher.deploy.netem clear

The launcher runs these as root in a drone's container (`docker exec -u 0`), which
has NET_ADMIN for this alone; the drone itself runs as a non-root user and cannot
use it. `apply` puts a netem qdisc on every interface but lo (egress, as netem
does) and exits 0, or exits 3 if the kernel has no netem (many VM and CI kernels
are built without sch_netem). `emulate` is the stand-in: it sends every outgoing
packet of the container to an NFQUEUE (iptables) and gives each its verdict itself,
dropping it with probability L/100 and releasing the rest after a delay drawn
uniformly from [D - J, D + J] ms, as netem's default distribution does. It runs
until SIGTERM, then removes its rule; it keeps a count of the packets it saw and
dropped in STATS. `clear` undoes either, and says what the stand-in dropped.

The NFQUEUE protocol is spoken over a raw netlink socket (no C library): bind the
queue, receive each packet's id (metadata only, never the payload), send a verdict.
The queue fails open: should it fill, packets pass undelayed rather than dropped.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import heapq
import os
import random
import select
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

EXIT_NO_NETEM = 3
PIDFILE = Path("/run/geoswarm-netem.pid")
# The stand-in's "dropped D of P packets", rewritten every STATS_PERIOD_S: a container
# whose drone has exited has lost its stand-in too (killed with it), but docker cp
# still reads the file from the stopped container.
STATS = Path("/run/geoswarm-netem.stats")
STATS_PERIOD_S = 0.5
QUEUE_NUM = 7
QUEUE_MAXLEN = 8192
NETLINK_NETFILTER = 12
NFNL_SUBSYS_QUEUE = 3
NFQNL_MSG_PACKET, NFQNL_MSG_VERDICT, NFQNL_MSG_CONFIG = 0, 1, 2
NFQA_CFG_CMD, NFQA_CFG_PARAMS, NFQA_CFG_QUEUE_MAXLEN = 1, 2, 3
NFQA_CFG_MASK, NFQA_CFG_FLAGS = 4, 5
NFQA_PACKET_HDR, NFQA_VERDICT_HDR = 1, 2
NFQNL_CFG_CMD_BIND, NFQNL_COPY_META, NFQA_CFG_F_FAIL_OPEN = 1, 1, 1
NF_DROP, NF_ACCEPT = 0, 1
NLM_F_REQUEST, NLM_F_ACK = 1, 4
NLMSG_ERROR = 2
RULE = ["OUTPUT", "!", "-o", "lo", "-j", "NFQUEUE", "--queue-num", str(QUEUE_NUM)]
RULE += ["--queue-bypass"]
STOP_WAIT_S = 5.0


def interfaces() -> list[str]:
    return sorted(p.name for p in Path("/sys/class/net").iterdir() if p.name != "lo")


def netem_args(delay_ms: float, jitter_ms: float, loss_pct: float) -> list[str]:
    args = ["netem", "delay", f"{delay_ms}ms"] + ([f"{jitter_ms}ms"] if jitter_ms else [])
    return args + (["loss", f"{loss_pct}%"] if loss_pct else [])


def apply(delay_ms: float, jitter_ms: float, loss_pct: float) -> int:
    """Kernel netem on every interface; EXIT_NO_NETEM if this kernel has none."""
    for dev in interfaces():
        argv = ["tc", "qdisc", "replace", "dev", dev, "root"]
        done = _run([*argv, *netem_args(delay_ms, jitter_ms, loss_pct)])
        if done.returncode != 0:
            if "unknown" in done.stderr.lower():  # "Specified qdisc kind is unknown."
                print("netem: the kernel has no sch_netem", file=sys.stderr)
                return EXIT_NO_NETEM
            print(f"netem: tc on {dev}: {done.stderr.strip()}", file=sys.stderr)
            return 1
    print(f"netem: kernel netem on {', '.join(interfaces())}")
    return 0


def clear() -> int:
    """Remove kernel netem qdiscs and stop the emulator, whichever is in place."""
    for dev in interfaces():
        _run(["tc", "qdisc", "del", "dev", dev, "root"])  # fails harmlessly if none
    with contextlib.suppress(OSError, ValueError):
        pid = int(PIDFILE.read_text())
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_WAIT_S
        while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
    while _run(["iptables", "-w", "-D", *RULE]).returncode == 0:
        pass  # a rule an emulator killed with SIGKILL left behind
    print(f"netem: cleared{_stand_in_stats()}")
    return 0


def _stand_in_stats() -> str:
    """'; dropped D of P packets' from the stand-in that ran here, if one did."""
    try:
        said = STATS.read_text().strip()
    except OSError:
        return ""
    STATS.unlink(missing_ok=True)
    return f"; {said}"


def _write_stats(counts: list[int]) -> None:
    staged = STATS.with_suffix(".tmp")
    staged.write_text(f"dropped {counts[0]} of {counts[1]} packets\n")
    staged.replace(STATS)  # whole or not at all, for a reader at any moment


def _run(argv: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, capture_output=True, text=True, check=False)


# ---- the NFQUEUE stand-in ---------------------------------------------------------


def _attr(kind: int, payload: bytes) -> bytes:
    length = 4 + len(payload)
    return struct.pack("=HH", length, kind) + payload + b"\0" * (-length % 4)


def _message(msg_type: int, payload: bytes, seq: int, *, ack: bool = True) -> bytes:
    """An nfnetlink message to the queue subsystem, for queue QUEUE_NUM."""
    body = struct.pack("=BBH", socket.AF_UNSPEC, 0, socket.htons(QUEUE_NUM)) + payload
    flags = NLM_F_REQUEST | (NLM_F_ACK if ack else 0)
    kind = (NFNL_SUBSYS_QUEUE << 8) | msg_type
    return struct.pack("=IHHII", 16 + len(body), kind, flags, seq, 0) + body


def _messages(data: bytes) -> list[tuple[int, bytes]]:
    """(type, payload) of each netlink message in one datagram."""
    found, offset = [], 0
    while offset + 16 <= len(data):
        length, kind = struct.unpack_from("=IH", data, offset)
        if length < 16:
            break
        found.append((kind, data[offset + 16 : offset + length]))
        offset += (length + 3) & ~3
    return found


def _packet_id(payload: bytes) -> int | None:
    """The id in an NFQNL_MSG_PACKET's NFQA_PACKET_HDR attribute."""
    offset = 4  # past the nfgenmsg header
    while offset + 4 <= len(payload):
        length, kind = struct.unpack_from("=HH", payload, offset)
        if length < 4:
            return None
        if kind & 0x7FFF == NFQA_PACKET_HDR:
            return int(struct.unpack_from("!I", payload, offset + 4)[0])
        offset += (length + 3) & ~3
    return None


class Queue:
    """A bound NFQUEUE: `packets()` yields arriving ids, `verdict(id, accept)` answers."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, NETLINK_NETFILTER)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind((0, 0))
        self.seq = 0
        bind = _attr(NFQA_CFG_CMD, struct.pack("=BBH", NFQNL_CFG_CMD_BIND, 0, 0))
        params = _attr(NFQA_CFG_PARAMS, struct.pack("!IB", 0, NFQNL_COPY_META))
        limits = _attr(NFQA_CFG_QUEUE_MAXLEN, struct.pack("!I", QUEUE_MAXLEN))
        fail_open = struct.pack("!I", NFQA_CFG_F_FAIL_OPEN)
        flags = _attr(NFQA_CFG_FLAGS, fail_open) + _attr(NFQA_CFG_MASK, fail_open)
        for payload in (bind, params + limits + flags):
            self._request(NFQNL_MSG_CONFIG, payload)

    def _request(self, msg_type: int, payload: bytes) -> None:
        self.seq += 1
        self.sock.send(_message(msg_type, payload, self.seq))
        for kind, body in _messages(self.sock.recv(65536)):
            error = struct.unpack_from("=i", body)[0] if kind == NLMSG_ERROR else 0
            if error:
                raise OSError(-error, f"nfqueue config: {os.strerror(-error)}")

    def packets(self) -> list[int]:
        ids = []
        for kind, body in _messages(self.sock.recv(1 << 16)):
            packet = _packet_id(body) if kind == (NFNL_SUBSYS_QUEUE << 8) else None
            if packet is not None:
                ids.append(packet)
        return ids

    def verdict(self, packet: int, *, accept: bool) -> None:
        self.seq += 1
        header = struct.pack("!II", NF_ACCEPT if accept else NF_DROP, packet)
        verdict = _attr(NFQA_VERDICT_HDR, header)
        self.sock.send(_message(NFQNL_MSG_VERDICT, verdict, self.seq, ack=False))


def emulate(delay_ms: float, jitter_ms: float, loss_pct: float) -> int:
    """Hold every outgoing packet for its delay (or drop it) until SIGTERM."""
    stop: list[int] = []

    def on_signal(signo: int, frame: FrameType | None) -> None:
        stop.append(signo)

    for signo in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signo, on_signal)
    queue = Queue()
    if _run(["iptables", "-w", "-I", *RULE]).returncode != 0:
        print("netem: iptables could not add the NFQUEUE rule", file=sys.stderr)
        return 1
    PIDFILE.write_text(str(os.getpid()))
    print(f"netem: emulating delay {delay_ms} ± {jitter_ms} ms, loss {loss_pct} %", flush=True)
    counts = [0, 0]  # dropped, seen
    try:
        _serve(queue, delay_ms / 1e3, jitter_ms / 1e3, loss_pct / 100, stop=stop, counts=counts)
    finally:
        _run(["iptables", "-w", "-D", *RULE])
        PIDFILE.unlink(missing_ok=True)
        _write_stats(counts)
    return 0


def _serve(
    queue: Queue,
    delay_s: float,
    jitter_s: float,
    loss: float,
    *,
    stop: list[int],
    counts: list[int],
) -> None:
    """Verdicts until `stop`; `counts` is [dropped, seen], kept up to date (and in STATS)."""
    rng = random.Random()
    held: list[tuple[float, int]] = []
    written_at = 0.0
    while not stop:
        now = time.monotonic()
        if now - written_at >= STATS_PERIOD_S:
            _write_stats(counts)
            written_at = now
        while held and held[0][0] <= now:
            queue.verdict(heapq.heappop(held)[1], accept=True)
        timeout = max(0.0, held[0][0] - now) if held else 0.5
        with contextlib.suppress(InterruptedError):
            ready, _, _ = select.select([queue.sock], [], [], timeout)
            if not ready:
                continue
            now = time.monotonic()
            for packet in _arrivals(queue):
                counts[1] += 1
                if rng.random() < loss:
                    counts[0] += 1
                    queue.verdict(packet, accept=False)
                else:
                    due = now + max(0.0, rng.uniform(delay_s - jitter_s, delay_s + jitter_s))
                    heapq.heappush(held, (due, packet))
    for _, packet in held:
        queue.verdict(packet, accept=True)


def _arrivals(queue: Queue) -> list[int]:
    try:
        return queue.packets()
    except OSError as err:
        if err.errno == errno.ENOBUFS:
            return []  # the kernel dropped queue notices we were too slow for; go on
        raise


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m launcher.deploy.netem")
    parser.add_argument("action", choices=("apply", "emulate", "clear"))
    parser.add_argument("--delay-ms", type=float, default=0.0)
    parser.add_argument("--jitter-ms", type=float, default=0.0)
    parser.add_argument("--loss-pct", type=float, default=0.0)
    args = parser.parse_args(argv)
    if args.action == "clear":
        return clear()
    shape = (args.delay_ms, args.jitter_ms, args.loss_pct)
    return apply(*shape) if args.action == "apply" else emulate(*shape)


if __name__ == "__main__":
    sys.exit(main())
