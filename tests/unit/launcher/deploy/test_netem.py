"""The netem stand-in's NFQUEUE messages (launcher.deploy.netem), built and parsed
without a socket: the kernel's byte layout, checked field by field."""

from __future__ import annotations

import socket
import struct

from launcher.deploy import netem


def test_the_tc_arguments_say_what_the_fault_asks() -> None:
    assert netem.netem_args(100.0, 20.0, 5.0) == ["netem", "delay", "100.0ms", "20.0ms", "loss",
                                                  "5.0%"]  # fmt: skip
    assert netem.netem_args(50.0, 0.0, 0.0) == ["netem", "delay", "50.0ms"]


def test_a_verdict_message_carries_the_queue_the_verdict_and_the_packet_id() -> None:
    header = struct.pack("!II", netem.NF_DROP, 4242)
    verdict = netem._attr(netem.NFQA_VERDICT_HDR, header)
    message = netem._message(netem.NFQNL_MSG_VERDICT, verdict, 9, ack=False)
    length, kind, flags, seq, _ = struct.unpack_from("=IHHII", message)
    assert (length, seq) == (len(message), 9)
    assert kind == (netem.NFNL_SUBSYS_QUEUE << 8) | netem.NFQNL_MSG_VERDICT
    assert flags == netem.NLM_F_REQUEST
    family, version, queue = struct.unpack_from("=BBH", message, 16)
    assert (family, version, socket.ntohs(queue)) == (socket.AF_UNSPEC, 0, netem.QUEUE_NUM)
    attr_len, attr_kind = struct.unpack_from("=HH", message, 20)
    assert (attr_len, attr_kind) == (12, netem.NFQA_VERDICT_HDR)
    assert struct.unpack_from("!II", message, 24) == (netem.NF_DROP, 4242)


def test_packet_ids_are_read_from_every_message_of_a_datagram() -> None:
    def packet(packet_id: int) -> bytes:
        mark = netem._attr(3, b"\0\0\0\1")  # an attribute before the header is skipped
        hdr = netem._attr(netem.NFQA_PACKET_HDR | 0x8000, struct.pack("!IHB", packet_id, 8, 3))
        return netem._message(netem.NFQNL_MSG_PACKET, mark + hdr, 0, ack=False)

    datagram = packet(7) + packet(8)
    found = [netem._packet_id(body) for _, body in netem._messages(datagram)]
    assert found == [7, 8]
    assert netem._packet_id(b"\0\0\0\0") is None
