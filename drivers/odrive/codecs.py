"""The two firmware codecs by firmware name ("0.5" -> `codec05.CODEC_05`, "0.6" -> `codec06.CODEC_06`)."""

from __future__ import annotations

from typing import Final

from drivers.odrive.codec05 import CODEC_05
from drivers.odrive.codec06 import CODEC_06
from drivers.odrive.frames import Codec, Firmware

__all__ = ["CODECS", "codec_for"]

CODECS: Final[dict[str, Codec]] = {"0.5": CODEC_05, "0.6": CODEC_06}


def codec_for(firmware: Firmware | str) -> Codec:
    """The codec of `firmware` ("0.5" or "0.6"); ValueError otherwise."""
    try:
        return CODECS[firmware]
    except KeyError:
        raise ValueError(f"ODrive firmware must be one of {sorted(CODECS)}, got {firmware!r}") from None
