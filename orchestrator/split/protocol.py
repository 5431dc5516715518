"""The wire format of a split run and its UDP transport (docs/split.md has the full description).

Every datagram is one message: a 56-byte little-endian header and a payload.

    offset size type  field
    0      4    char  magic "TCS2"
    4      1    u8    type (below)
    5      1    u8    flags (0; reserved)
    6      2    u16   link id (SAMPLE, INIT; 0 otherwise)
    8      8    u64   seq: the sample's number on its link, from 0 (SAMPLE); 0 otherwise
    16     8    i64   tick: the sender's tick (SAMPLE: send tick, t = tick * base_step; PROGRESS/FINISHED:
                      the last tick the sender has completed, -1 before the first)
    24     8    f64   wall: the sender's clock (time.time(), s) when it sent the datagram
    32     4    u32   n: payload items
    36     4    -     zero padding
    40     16   u8    token: the run's (or the device session's) 16 random bytes; zero in a HELLO
    56     8n         payload: n f64 values (SAMPLE, INIT), n u64 counts (PROGRESS, FINISHED), n bytes UTF-8 (FAILED)

Types: SAMPLE 1 (one sample of a link), INIT 2 (a producer's value after initialization), PROGRESS 3
(a null message: every sample sent at ticks <= tick is on its way; payload: samples sent so far on each
of the sender's crossing links, in link-id order), READY 4 (initialized; from a device: the session is
yours, its token is in the header), FINISHED 5 (last PROGRESS; to a device: the session ends), FAILED 6
(the sender stopped: why), HELLO 7 (bridge to device: open a session).

Trust: a Transport reads only datagrams from its peer's address that carry its token; every other
datagram is dropped and counted (``Transport.dropped``), also those queued before the peer was known.
"""
from __future__ import annotations

import hmac
import select
import socket
import struct
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

MAGIC = b"TCS2"
HEADER = struct.Struct("<4sBBHQqdI4x16s")
TOKEN_BYTES = 16
NO_TOKEN = bytes(TOKEN_BYTES)
SAMPLE, INIT, PROGRESS, READY, FINISHED, FAILED, HELLO = 1, 2, 3, 4, 5, 6, 7
TYPE_NAMES = {SAMPLE: "SAMPLE", INIT: "INIT", PROGRESS: "PROGRESS", READY: "READY", FINISHED: "FINISHED",
              FAILED: "FAILED", HELLO: "HELLO"}
MAX_DATAGRAM = 65507
RECEIVE_BUFFER = 4 << 20          # bytes asked for (Linux caps it at net.core.rmem_max)
SENDERS_KEPT = 8                  # the first few foreign senders are named in the statistics


class ProtocolError(ValueError):
    pass


@dataclass
class Message:
    type: int
    link: int
    seq: int
    tick: int
    wall: float
    payload: object               # np.ndarray of float64 / list of int / str
    received: float = 0.0         # receiver's time.time() on arrival
    token: bytes = NO_TOKEN


def parse_token(text, where: str) -> bytes:
    """A token written as 32 hex digits (a side's config, the coordinator's pipe)."""
    try:
        token = bytes.fromhex(text)
    except (TypeError, ValueError):
        token = b""
    if len(token) != TOKEN_BYTES or token == NO_TOKEN:
        raise ValueError(f"{where}: expected {2 * TOKEN_BYTES} hex digits, not all zero (the run's token, the "
                         f"same on both sides: python -c 'import secrets; print(secrets.token_hex(16))'), got "
                         f"{'nothing' if text is None else repr(text)}")
    return token


def pack(type_: int, *, token: bytes = NO_TOKEN, link: int = 0, seq: int = 0, tick: int = 0, values=None,
         counts=None, text=None, wall: float | None = None) -> bytes:
    wall = time.time() if wall is None else wall
    if values is not None:
        body = np.ascontiguousarray(values, dtype="<f8").tobytes()
        n = len(body) // 8
    elif counts is not None:
        body = struct.pack(f"<{len(counts)}Q", *counts)
        n = len(counts)
    elif text is not None:
        body = text.encode("utf-8")[:MAX_DATAGRAM - HEADER.size]
        n = len(body)
    else:
        body, n = b"", 0
    return HEADER.pack(MAGIC, type_, 0, link, seq, tick, wall, n, token) + body


def unpack(data: bytes) -> Message:
    if len(data) < HEADER.size:
        raise ProtocolError(f"datagram of {len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, type_, _flags, link, seq, tick, wall, n, token = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {magic!r}")
    body = data[HEADER.size:]
    if type_ in (SAMPLE, INIT):
        if len(body) != 8 * n:
            raise ProtocolError(f"{TYPE_NAMES[type_]} with n = {n} but {len(body)} payload bytes")
        payload = np.frombuffer(body, dtype="<f8").astype(float)
    elif type_ in (PROGRESS, FINISHED):
        if len(body) != 8 * n:
            raise ProtocolError(f"{TYPE_NAMES[type_]} with n = {n} but {len(body)} payload bytes")
        payload = list(struct.unpack(f"<{n}Q", body))
    elif type_ == FAILED:
        payload = body[:n].decode("utf-8", "replace")
    elif type_ in (READY, HELLO):
        payload = None
    else:
        raise ProtocolError(f"unknown message type {type_}")
    return Message(type_, link, seq, tick, wall, payload, token=token)


def resolve(host: str, port: int) -> tuple[str, int]:
    """The IPv4 address datagrams from ``host:port`` come from (what recvfrom reports)."""
    return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]


class Transport:
    """One UDP socket bound to ``host`` on an OS-chosen port (or ``port``), talking to one peer.

    ``token``: the run's token, sent in every datagram and required in every datagram read (None: a
    device bridge before its handshake; it reads the device's datagrams whatever their token)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, token: bytes | None = NO_TOKEN):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
        except OSError:
            pass
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.token = token
        self.peer = None
        self.peer_gone = False     # the peer's port refused a datagram (ICMP port unreachable)
        self.sent = 0
        self.dropped = {"foreign": 0, "token": 0, "undecodable": 0}
        self.foreign_senders: list[str] = []
        self._early = deque()      # the peer's datagrams that came before connect()

    def connect(self, host: str, port: int) -> None:
        """From now on only the peer's datagrams reach the socket (the kernel filters them); what was
        queued before is sorted now: the peer's kept, the rest dropped and counted."""
        self.peer = resolve(host, port)
        self.sock.connect(self.peer)
        while True:
            try:
                data, sender = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                break
            msg = self._accept(data, sender)
            if msg is not None:
                self._early.append(msg)

    def send(self, type_: int, **fields) -> None:
        """One message to the peer, with this transport's token."""
        try:
            self.sock.send(pack(type_, token=self.token or NO_TOKEN, **fields))
            self.sent += 1
        except ConnectionRefusedError:
            self.peer_gone = True
        except BlockingIOError:           # send buffer full: a real network drops it too
            pass

    def receive(self, timeout: float = 0.0) -> Message | None:
        """The peer's next message, waiting at most ``timeout`` seconds (0: only what has arrived)."""
        if self._early:
            return self._early.popleft()
        while True:
            try:
                data, sender = self.sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                if timeout <= 0:
                    return None
                ready, _, _ = select.select([self.sock], [], [], timeout)
                if not ready:
                    return None
                timeout = 0.0
                continue
            except ConnectionRefusedError:     # reported once; what is queued is still to be read
                self.peer_gone = True
                continue
            msg = self._accept(data, sender)
            if msg is not None:
                return msg

    def _accept(self, data: bytes, sender) -> Message | None:
        """The message if it is the peer's (its address, its token), else None (counted)."""
        if sender[:2] != self.peer:
            self.dropped["foreign"] += 1
            if len(self.foreign_senders) < SENDERS_KEPT:
                self.foreign_senders.append(f"{sender[0]}:{sender[1]}")
            return None
        try:
            msg = unpack(data)
        except ProtocolError:
            self.dropped["undecodable"] += 1
            return None
        if self.token is not None and not hmac.compare_digest(msg.token, self.token):
            self.dropped["token"] += 1
            return None
        msg.received = time.time()
        return msg

    def stats(self) -> dict:
        return {"sent": self.sent, "dropped": dict(self.dropped), "foreign_senders": list(self.foreign_senders),
                "address": list(self.address)}

    def close(self) -> None:
        self.sock.close()
