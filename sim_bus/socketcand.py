"""The socketcand protocol the hub speaks, as pure functions: cut a text stream into messages,
parse a client's ``send``, format a ``frame`` for a client.

Messages are delimited by ``<`` and ``>``; the subset of raw mode python-can 4.x uses:
    server: ``< frame ID SECS.USECS DATA >``  ID 3 hex digits (11-bit) or 8 (29-bit), DATA the
            payload bytes as one run of hex digits (empty payload: two spaces, as socketcand)
    client: ``< send ID LEN B0 B1 ... >``    LEN and each byte in hex, bytes unpadded ("0", "ff")
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Final

import can

_HEX_ID = re.compile(r"^[0-9A-Fa-f]{1,8}$")
_HEX_BYTE = re.compile(r"^[0-9A-Fa-f]{1,2}$")
MAX_MESSAGE_CHARS: Final = 4096  # a "message" longer than this without '>' is garbage


@dataclass(frozen=True, slots=True)
class Message:
    """One ``< ... >`` message, split into its whitespace-separated tokens."""

    tokens: list[str]


@dataclass(frozen=True, slots=True)
class Garbage:
    """Input skipped because it is not a message; `what` says what it was (for the log)."""

    what: str


def split_messages(buffer: str) -> tuple[list[Message | Garbage], str]:
    """Cut the complete messages off the front of buffer: (messages and garbage in order, the rest).

    The rest is an unfinished message (from its ``<``) or empty. The last ``<`` before a ``>``
    starts the message, so a truncated one is skipped as garbage.
    """
    out: list[Message | Garbage] = []
    buf = buffer
    while buf:
        end = buf.find(">")
        if end == -1:
            start = buf.find("<")
            if start == -1:
                if buf.strip():
                    out.append(Garbage(f"garbage {buf[:40]!r}"))
                buf = ""
            elif len(buf) - start > MAX_MESSAGE_CHARS:
                out.append(Garbage("message too long"))
                buf = ""
            else:
                if buf[:start].strip():
                    out.append(Garbage(f"garbage {buf[:start][:40]!r}"))
                buf = buf[start:]
            break
        start = buf.rfind("<", 0, end)
        if start == -1:
            out.append(Garbage(f"garbage {buf[: end + 1][:40]!r}"))
        else:
            if buf[:start].strip():
                out.append(Garbage(f"garbage {buf[:start][:40]!r}"))
            out.append(Message(buf[start + 1 : end].split()))
        buf = buf[end + 1 :]
    return out, buf


def format_frame(msg: can.Message) -> str:
    """A received CAN frame as socketcand sends it to a raw-mode client (now if it has no timestamp)."""
    ts = msg.timestamp if msg.timestamp > 0.0 else time.time()
    secs = int(ts)
    usecs = min(999_999, round((ts - secs) * 1e6))
    can_id = f"{msg.arbitration_id & 0x1FFFFFFF:08X}" if msg.is_extended_id else f"{msg.arbitration_id & 0x7FF:03X}"
    return f"< frame {can_id} {secs}.{usecs:06d} {bytes(msg.data).hex().upper()} >"


def parse_send(tokens: list[str]) -> can.Message:
    """Tokens of ``< send ID LEN B0 ... >`` (without "send") → a Message; ValueError if malformed."""
    if len(tokens) < 2:
        raise ValueError("send: expected ID LEN [bytes]")
    id_tok, len_tok, byte_toks = tokens[0], tokens[1], tokens[2:]
    if not _HEX_ID.match(id_tok):
        raise ValueError(f"send: bad id {id_tok!r}")
    can_id = int(id_tok, 16)
    is_ext = len(id_tok) == 8  # python-can and socketcand write 3 digits (11-bit) or 8 (29-bit)
    if not is_ext and can_id > 0x7FF:
        raise ValueError(f"send: 11-bit id {id_tok!r} out of range")
    if is_ext and can_id > 0x1FFFFFFF:
        raise ValueError(f"send: 29-bit id {id_tok!r} out of range")
    if not _HEX_BYTE.match(len_tok):
        raise ValueError(f"send: bad length {len_tok!r}")
    length = int(len_tok, 16)
    if length > 8:
        raise ValueError(f"send: length {length} > 8")
    if length != len(byte_toks):
        raise ValueError(f"send: length {length} but {len(byte_toks)} data bytes")
    data = bytearray()
    for tok in byte_toks:
        if not _HEX_BYTE.match(tok):
            raise ValueError(f"send: bad data byte {tok!r}")
        data.append(int(tok, 16))
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=is_ext, dlc=length)


def clean_text(text: str) -> str:
    """text made safe inside a message (no delimiters, one line)."""
    return text.replace("<", "(").replace(">", ")").replace("\n", " ")
