"""Reply decoders with the (address, reply) -> value signature `RoboclawPort._transact` takes.

Each raises `drivers.roboclaw.protocol.BadReply` (or a subclass) for a reply that must not be used.
"""

from __future__ import annotations

from collections.abc import Callable

from drivers.roboclaw.protocol import CMD_READ_ISPEEDS, check_ack, decode_encoder, decode_speed_pair, decode_version

__all__ = ["ack", "encoder_decoder", "ispeeds", "version"]


def ack(address: int, reply: bytes) -> bool:
    """True for a write's 0xFF acknowledgement."""
    check_ack(reply)
    return True


def ispeeds(address: int, reply: bytes) -> tuple[int, int]:
    """(M1, M2) speeds [counts/s] of a 79 reply."""
    return decode_speed_pair(address, CMD_READ_ISPEEDS, reply)


def version(address: int, reply: bytes) -> str:
    """The text of a 21 (Read Version) reply."""
    return decode_version(address, reply)


def encoder_decoder(command: int) -> Callable[[int, bytes], tuple[int, int]]:
    """The decoder of a 16 or 17 reply: (u32 count, status byte)."""

    def decode(address: int, reply: bytes) -> tuple[int, int]:
        return decode_encoder(address, command, reply)

    return decode
