"""An HDRI as a viewer's backdrop (no bpy): made small by area averages and
written as a Radiance RGBE (.hdr) file, numpy only.

* ``downsized(pixels, max_width, max_height)``: an equirect image (H, W, C), row 0 at
  the bottom, made at most ``max_width`` x ``max_height``, each pixel the solid-angle
  weighted mean of what it covers (``prt.envmap.reduce_equirect`` where a whole factor
  divides the size, else fractional overlaps of the same weights): the light is kept.
* ``encode(pixels)``: the .hdr file of linear RGB (H, W, 3), row 0 at the bottom (as
  Blender stores an image; the file's first row is its top): the header, then flat
  scanlines of (R, G, B, E) bytes, no run-length encoding.
* ``decode(data)``: the inverse for a file ``encode`` wrote: (H, W, 3) float64, row 0 at
  the bottom.

Encoding: a pixel's largest channel x = f 2^e (f in [0.5, 1)) sets the shared exponent
byte E = e + 128, and each channel's mantissa is round(c 2^(8 - e)) (256 carries into the
next exponent), so it decodes as m 2^(E - 136), as three.js's HDRLoader reads it. Each
channel is then within half a step, 2^(E - 137), of its value: at most x / 256 (x / 255.5
where x rounded up into the next exponent), 0.39 % of the pixel's largest channel;
NaN, infinite and negative values are written as 0, values past 2^127 as the largest
the format holds, and below 2^-128 as black. A normalised pixel's largest mantissa is at
least 128, so no pixel starts a run-length scanline (2, 2, b < 128) and every reader
takes the scanlines as flat.
"""

from __future__ import annotations

import re

import numpy as np
import numpy.typing as npt

from . import envmap

__all__ = ["MAX_WIDTH", "MAX_HEIGHT", "downsized", "encode", "decode"]

MAX_WIDTH, MAX_HEIGHT = 1024, 512  # the backdrop's largest size: 2 MiB as RGBE


def _overlaps(out_edges: np.ndarray, in_edges: np.ndarray) -> np.ndarray:
    """(n_out, n_in) float32: how much of each output interval each input interval
    covers, each row summing to 1 (edges increasing)."""
    low = np.maximum(out_edges[:-1, None], in_edges[None, :-1])
    high = np.minimum(out_edges[1:, None], in_edges[None, 1:])
    weights = np.clip(high - low, 0.0, None)
    return (weights / weights.sum(axis=1, keepdims=True)).astype(np.float32)


def downsized(pixels: npt.ArrayLike, max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT) -> np.ndarray:
    """``pixels`` (H, W, C) at most ``max_width`` x ``max_height`` (float32): whole
    factors by ``envmap.reduce_equirect``; a size no whole factor brings under the bounds
    by fractional overlaps, rows weighted by the z range they span (their solid angle)
    and columns by their u range, so each output pixel is again the solid-angle mean of
    what it covers. NaN/Inf and negative values count as 0."""
    small = envmap.reduce_equirect(pixels, max_height)
    clean = np.nan_to_num(np.clip(small, 0.0, None), nan=0.0, posinf=0.0).astype(np.float32)
    height, width = small.shape[:2]
    if height <= max_height and width <= max_width:
        return clean
    out_h, out_w = min(height, max_height), min(width, max_width)
    z = lambda n: -np.cos(np.pi * np.arange(n + 1) / n)  # noqa: E731 (row edges, bottom first)
    rows, cols = _overlaps(z(out_h), z(height)), _overlaps(np.linspace(0, 1, out_w + 1), np.linspace(0, 1, width + 1))
    return np.einsum("wj,rjc->rwc", cols, np.tensordot(rows, clean, axes=(1, 0))).astype(np.float32)


def _header(height: int, width: int) -> bytes:
    return f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n".encode("ascii")


def encode(pixels: npt.ArrayLike) -> bytes:
    """The Radiance .hdr file of linear RGB ``pixels`` (H, W, 3), row 0 at the bottom."""
    rgb = np.asarray(pixels, dtype=np.float64)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise ValueError(f"an RGBE image takes (H, W, 3) pixels, got shape {rgb.shape}")
    rgb = np.clip(np.nan_to_num(rgb[::-1], nan=0.0, posinf=0.0, neginf=0.0), 0.0, None)  # top row first
    peak = rgb.max(axis=2)
    _, exponent = np.frexp(peak)
    mantissa = np.rint(np.ldexp(rgb, (8 - exponent)[..., None]))
    carry = mantissa.max(axis=2) >= 256.0  # a peak just below 2^e rounds up to 2^e
    exponent = np.where(carry, exponent + 1, exponent)
    mantissa = np.where(carry[..., None], np.rint(np.ldexp(rgb, (8 - exponent)[..., None])), mantissa)
    out = np.zeros(rgb.shape[:2] + (4,), dtype=np.uint8)
    lit = (peak > 0.0) & (exponent > -128)
    big = exponent > 127
    out[..., :3] = np.where(lit[..., None], np.clip(mantissa, 0, 255), 0).astype(np.uint8)
    out[..., 3] = np.where(lit, np.clip(exponent + 128, 1, 255), 0).astype(np.uint8)
    out[big] = 255
    return _header(*rgb.shape[:2]) + out.tobytes()


_SIZE = re.compile(rb"-Y (\d+) \+X (\d+)\n")


def decode(data: bytes) -> np.ndarray:
    """(H, W, 3) float64 of an .hdr file ``encode`` wrote (flat scanlines), row 0 at the
    bottom: m 2^(E - 136), E = 0 black. ValueError for any other file."""
    if not data.startswith(b"#?RADIANCE\n") or b"FORMAT=32-bit_rle_rgbe\n" not in data:
        raise ValueError("not a Radiance RGBE file")
    end = data.find(b"\n\n")
    size = _SIZE.match(data, end + 2) if end >= 0 else None
    if size is None:
        raise ValueError("no -Y H +X W size line after the header")
    height, width = int(size.group(1)), int(size.group(2))
    body = np.frombuffer(data, dtype=np.uint8, offset=size.end())
    if body.size != height * width * 4:
        raise ValueError(f"{body.size} bytes of pixels for {width} x {height} flat RGBE (want {height * width * 4})")
    rgbe = body.reshape(height, width, 4).astype(np.float64)
    scale = np.where(rgbe[..., 3] > 0, np.ldexp(1.0, rgbe[..., 3].astype(np.int64) - 136), 0.0)
    return (rgbe[..., :3] * scale[..., None])[::-1]
