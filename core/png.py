"""8-bit sRGB PNG previews of linear images (zlib only; for demos, benchmarks and plots)."""
from __future__ import annotations

import struct
import zlib

import numpy as np


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Linear [0, ∞) → sRGB-encoded [0, 1], clipped."""
    x = np.clip(np.nan_to_num(np.asarray(x, np.float64)), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_png(path, rgb: np.ndarray, bottom_up: bool = True, exposure: float = 1.0, encode_srgb: bool = True) -> None:
    """Write (h, w, 3|4) linear floats (or uint8 when already encoded) as an 8-bit RGB PNG."""
    a = np.asarray(rgb)
    if a.dtype != np.uint8:
        a = a[..., :3] * exposure
        a = linear_to_srgb(a) if encode_srgb else np.clip(a, 0, 1)
        a = np.round(a * 255).astype(np.uint8)
    else:
        a = a[..., :3]
    if bottom_up:
        a = a[::-1]
    h, w = a.shape[:2]
    raw = b"".join(b"\x00" + a[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    with open(path, "wb") as f:
        f.write(png)
