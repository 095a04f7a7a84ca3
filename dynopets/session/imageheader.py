"""Size and completeness of a PNG or JPEG file from its bytes, without decoding the pixels.

The session check (:mod:`dynopets.session.check`) needs each RGB frame's size and whether the file
is whole; decoding 500 JPEGs for that took ~1.3 s of CPU at 640x480. The layouts used:

* PNG (ISO/IEC 15948, section 5): the 8-byte signature ``89 50 4E 47 0D 0A 1A 0A``, then the IHDR chunk
  (length 13, type ``IHDR``, width and height as big-endian uint32); a complete file ends with the
  IEND chunk (type ``IEND``, CRC ``AE 42 60 82``).
* JPEG (ITU-T T.81, annex B): SOI ``FF D8``; marker segments ``FF xx`` with a big-endian uint16 length
  that counts itself; the frame header SOFn (``C0``-``CF`` except ``C4`` DHT, ``C8`` JPG, ``CC`` DAC)
  holds precision (1 byte), height and width (uint16 each); a complete file ends with EOI ``FF D9``.

Cameras and encoders sometimes append padding after the end marker, so the end marker is looked for
in the last ``TAIL`` bytes rather than at the very end.
"""

from __future__ import annotations

import os
import struct

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TAIL = 1024


class ImageHeaderError(ValueError):
    """The bytes are not a complete PNG or JPEG file (the message says what is wrong)."""


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(height, width)`` of a PNG or JPEG file, read from its header.

    Parameters
    ----------
    path : path

    Returns
    -------
    size : (int, int)
        Height and width in pixels.

    Raises
    ------
    OSError
        The file cannot be read.
    ImageHeaderError
        Neither PNG nor JPEG, a header cut short, or no end marker (a truncated file).
    """
    with open(path, "rb") as f:
        data = f.read()
    if data.startswith(PNG_SIGNATURE):
        return _png_size(data)
    if data.startswith(b"\xff\xd8"):
        return _jpeg_size(data)
    raise ImageHeaderError("neither a PNG nor a JPEG file (unknown signature)")


def _png_size(data: bytes) -> tuple[int, int]:
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise ImageHeaderError("PNG without an IHDR header")
    w, h = struct.unpack(">II", data[16:24])
    if b"IEND" not in data[-TAIL:]:
        raise ImageHeaderError("truncated PNG (no IEND chunk at the end)")
    return int(h), int(w)


def _jpeg_size(data: bytes) -> tuple[int, int]:
    k, n = 2, len(data)
    size = None
    while k + 4 <= n:
        if data[k] != 0xFF:
            raise ImageHeaderError(f"corrupt JPEG (no marker at byte {k})")
        m = data[k + 1]
        if m == 0xFF:  # fill byte before a marker
            k += 1
            continue
        if m == 0x01 or 0xD0 <= m <= 0xD7:  # TEM, RSTn: no length
            k += 2
            continue
        if m in (0xD9, 0xDA):  # EOI or start of scan: the header is over
            break
        (length,) = struct.unpack(">H", data[k + 2:k + 4])
        if 0xC0 <= m <= 0xCF and m not in (0xC4, 0xC8, 0xCC):
            if k + 9 > n:
                break
            h, w = struct.unpack(">HH", data[k + 5:k + 9])
            size = (int(h), int(w))
            break
        k += 2 + length
    if size is None:
        raise ImageHeaderError("JPEG without a frame header (SOF) before its image data")
    if b"\xff\xd9" not in data[-TAIL:]:
        raise ImageHeaderError("truncated JPEG (no end-of-image marker at the end)")
    return size
