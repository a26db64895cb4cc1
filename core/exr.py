"""EXR output and input through the OpenEXR module (float32, linear, row 0 at the top in files)."""
from __future__ import annotations

import numpy as np


def write_exr(path, rgba: np.ndarray, extra: dict | None = None, bottom_up: bool = True) -> None:
    """Write rgba (h, w, 4) or (h, w, 3) float32 to ``path``; extra maps channel names to (h, w)
    float32 arrays (e.g. 'Z'). bottom_up: the array's row 0 is the image bottom (Blender's order)."""
    import OpenEXR

    rgba = np.asarray(rgba, np.float32)
    flip = (lambda a: a[::-1]) if bottom_up else (lambda a: a)
    channels = {}
    names = "RGBA"[: rgba.shape[2]]
    for i, c in enumerate(names):
        channels[c] = np.ascontiguousarray(flip(rgba[..., i]))
    for name, a in (extra or {}).items():
        channels[name] = np.ascontiguousarray(flip(np.asarray(a, np.float32)))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, channels) as f:
        f.write(str(path))


def read_exr(path, bottom_up: bool = True) -> dict:
    """Read every channel of every part of an EXR as {name: (h, w) float32}; with bottom_up row 0
    is the bottom. Blender writes multilayer EXRs as multi-part files (one part per pass); channel
    names keep their 'Layer.Pass.' prefixes. Pixels are copied inside the file's context, since
    OpenEXR releases them when the file closes."""
    import OpenEXR

    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            for name, ch in part.channels.items():
                a = np.asarray(ch.pixels, np.float32)
                out[name] = a[::-1].copy() if bottom_up else a.copy()
    return out
