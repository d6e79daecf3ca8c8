"""Procedural, tileable textures made with numpy from small JSON specs, cached by content hash.

A spec is a dict with a ``kind`` (wood, tiles, carpet, fabric, wallpaper, plaster, marble, leaves,
painting, mirror, blinds, sky, grass, landscape), a ``seed`` and kind-specific colours (floats in
0..1). ``make_texture(spec)`` returns an sRGB uint8 image; ``texture_file(spec)`` writes it once to
``$EVL_BENCH_CACHE/textures/<sha1>.png`` (default ``~/.cache/evl_bench``) and never overwrites it,
because SAPIEN caches textures by path.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

TEXTURE_VERSION = 1
SIZE = 256


def cache_dir() -> Path:
    root = Path(os.environ.get("EVL_BENCH_CACHE", Path.home() / ".cache" / "evl_bench"))
    return root / "textures"


def spec_hash(spec: dict) -> str:
    blob = json.dumps({"v": TEXTURE_VERSION, **spec}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(blob.encode()).hexdigest()


def texture_file(spec: dict) -> Path:
    """Path of the PNG for ``spec``, generated on first use (atomic write, never overwritten)."""
    from PIL import Image

    path = cache_dir() / f"{spec_hash(spec)}.png"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
        Image.fromarray(make_texture(spec)).save(tmp)
        os.replace(tmp, path)
    return path


def make_texture(spec: dict) -> np.ndarray:
    """The texture image (H, W, 3) uint8 for a spec; deterministic in the spec."""
    try:
        fn = _KINDS[spec["kind"]]
    except KeyError:
        raise ValueError(f"unknown texture kind {spec.get('kind')!r}; valid: {', '.join(_KINDS)}") from None
    rng = np.random.default_rng(int(spec.get("seed", 0)))
    img = fn(rng, spec)
    return (np.clip(img, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)


# -- noise ---------------------------------------------------------------------------------------


def noise(rng: np.random.Generator, h: int, w: int, cells: int) -> np.ndarray:
    """Periodic value noise in [0, 1] with ``cells`` lattice cells across (tiles seamlessly)."""
    ch, cw = max(1, cells * h // w), cells
    grid = rng.random((ch, cw))
    v = np.arange(h) * ch / h
    u = np.arange(w) * cw / w
    i0, j0 = v.astype(int), u.astype(int)
    fv, fu = v - i0, u - j0
    fv, fu = fv * fv * (3 - 2 * fv), fu * fu * (3 - 2 * fu)
    i1, j1 = (i0 + 1) % ch, (j0 + 1) % cw
    a = grid[i0][:, j0] * (1 - fu) + grid[i0][:, j1] * fu
    b = grid[i1][:, j0] * (1 - fu) + grid[i1][:, j1] * fu
    return a * (1 - fv[:, None]) + b * fv[:, None]


def fractal(rng: np.random.Generator, h: int, w: int, cells: int, octaves: int = 4) -> np.ndarray:
    out, amp, tot = np.zeros((h, w)), 1.0, 0.0
    for k in range(octaves):
        out += amp * noise(rng, h, w, cells * 2**k)
        tot += amp
        amp *= 0.5
    return out / tot


def _col(c) -> np.ndarray:
    return np.asarray(c, dtype=np.float64)[:3]


def _shade(base, f: np.ndarray) -> np.ndarray:
    """Base colour scaled per pixel by f (H, W)."""
    return _col(base)[None, None, :] * f[..., None]


def _mix(a, b, t: np.ndarray) -> np.ndarray:
    t = t[..., None]
    a = _col(a) if np.ndim(a) == 1 or isinstance(a, list | tuple) else a
    b = _col(b) if np.ndim(b) == 1 or isinstance(b, list | tuple) else b
    return a * (1 - t) + b * t


# -- kinds ---------------------------------------------------------------------------------------


def _wood(rng, spec):
    n = int(spec.get("planks", 6))
    h = w = SIZE
    v = np.arange(h)[:, None] / h
    u = np.arange(w)[None, :] / w
    warp = fractal(rng, h, w, 4, 3)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (v * 40 / max(1, n) ** 0.3 + 3.0 * warp))
    fine = noise(rng, h, w, 64)
    f = 0.82 + 0.1 * grain + 0.08 * fine
    if n > 1:
        row = np.minimum((v * n).astype(int), n - 1)
        offs = rng.random(n)
        tone = 0.85 + 0.3 * rng.random((n, 2))
        seg = ((u + offs[row]) % 1.0 < 0.5).astype(int)
        f = f * tone[row, seg]
        seam = (np.abs((v * n) - np.round(v * n)) < 0.012 * n) | (np.abs(((u + offs[row]) * 2) % 1.0) < 0.006)
        f = np.where(seam, f * 0.55, f)
    return _shade(spec["color"], f)


def _tiles(rng, spec):
    n = int(spec.get("n", 4))
    h = w = SIZE
    v = np.arange(h)[:, None] * n / h
    u = np.arange(w)[None, :] * n / w
    tone = 0.92 + 0.16 * rng.random((n, n))
    base = _shade(
        spec["color"], tone[v.astype(int) % n, u.astype(int) % n] * (0.95 + 0.05 * fractal(rng, h, w, 8, 3))
    )
    gw = 0.04
    grout = (np.abs(v - np.round(v)) < gw) | (np.abs(u - np.round(u)) < gw)
    g = np.broadcast_to(_col(spec["grout"]), base.shape)
    return np.where(grout[..., None], g, base)


def _carpet(rng, spec):
    f = 0.8 + 0.25 * noise(rng, SIZE, SIZE, 128) + 0.1 * fractal(rng, SIZE, SIZE, 8, 3)
    return _shade(spec["color"], f)


def _fabric(rng, spec):
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    weave = (
        0.5
        + 0.25 * np.sin(x * np.pi / 2) * np.sign(np.sin(y * np.pi / 8 + 0.1))
        + 0.25 * np.sin(y * np.pi / 2)
    )
    f = 0.85 + 0.1 * weave + 0.1 * fractal(rng, SIZE, SIZE, 8, 2)
    return _shade(spec["color"], f)


def _wallpaper(rng, spec):
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    pat = int(spec.get("pattern", 0))
    if pat == 0:  # stripes
        t = (np.sin(2 * np.pi * 8 * x) > 0.3).astype(float)
    elif pat == 1:  # dots in a half-drop lattice
        gx, gy = (x * 8) % 1 - 0.5, (y * 8 + 0.5 * (np.floor(x * 8) % 2)) % 1 - 0.5
        t = ((gx**2 + gy**2) < 0.06).astype(float)
    else:  # soft damask-like motif
        t = np.clip(
            np.sin(2 * np.pi * 4 * x) * np.sin(2 * np.pi * 4 * y) + 0.5 * np.cos(2 * np.pi * 8 * (x + y)),
            0,
            1,
        )
    img = _mix(spec["color"], spec["color2"], 0.6 * t)
    return img * (0.95 + 0.05 * fractal(rng, SIZE, SIZE, 8, 2))[..., None]


def _plaster(rng, spec):
    return _shade(spec["color"], 0.93 + 0.07 * fractal(rng, SIZE, SIZE, 4, 5))


def _marble(rng, spec):
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    turb = fractal(rng, SIZE, SIZE, 4, 5)
    veins = np.abs(np.sin(2 * np.pi * (x + y + 2.5 * turb)))
    f = 0.8 + 0.2 * veins**0.3
    return _shade(spec["color"], f)


def _leaves(rng, spec):
    f = fractal(rng, SIZE, SIZE, 16, 3)
    return _mix((0.12, 0.3, 0.1), (0.35, 0.6, 0.25), f)


def _painting(rng, spec):
    h = w = SIZE
    pal = rng.random((4, 3)) * 0.8 + 0.1
    style = int(rng.integers(0, 3))
    y, x = np.mgrid[0:h, 0:w] / h
    if style == 0:  # landscape bands
        horizon = 0.45 + 0.1 * (fractal(rng, 1, w, 4, 3)[0] - 0.5)
        img = np.where(
            (y < horizon)[..., None],
            _mix(pal[0], (0.95, 0.95, 1.0), y / horizon),
            _mix(pal[1], pal[2], (y - 0.45) * 1.8),
        )
    elif style == 1:  # colour blocks
        img = np.empty((h, w, 3))
        img[:] = pal[0]
        for _ in range(5):
            x0, y0 = rng.random(2) * 0.8
            x1, y1 = x0 + rng.uniform(0.1, 0.5), y0 + rng.uniform(0.1, 0.5)
            img[(x > x0) & (x < x1) & (y > y0) & (y < y1)] = pal[int(rng.integers(1, 4))]
    else:  # abstract swirl
        t = fractal(rng, h, w, 3, 4)
        img = _mix(_mix(pal[0], pal[1], t), pal[2], np.clip(np.sin(12 * t) * 0.5 + 0.5, 0, 1))
    return img * (0.92 + 0.08 * noise(rng, h, w, 64))[..., None]


def _mirror(rng, spec):
    y, x = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    sheen = 0.5 + 0.5 * np.cos(2 * np.pi * (x + y))
    return _mix((0.55, 0.62, 0.66), (0.85, 0.9, 0.93), sheen**3)


def _blinds(rng, spec):
    y = np.arange(SIZE)[:, None] / SIZE * np.ones((1, SIZE))
    f = 0.8 + 0.2 * np.abs(np.sin(np.pi * y * 24))
    return _shade((0.92, 0.9, 0.84), f)


def _sky(rng, spec):
    y = np.arange(SIZE)[:, None] / SIZE * np.ones((1, SIZE))
    clouds = np.clip((fractal(rng, SIZE, SIZE, 4, 5) - 0.5) * 3, 0, 1)
    return _mix(_mix((0.55, 0.72, 0.92), (0.3, 0.5, 0.85), y), (0.97, 0.97, 0.98), clouds)


def _grass(rng, spec):
    f = fractal(rng, SIZE, SIZE, 16, 4)
    return _mix((0.2, 0.35, 0.12), (0.4, 0.55, 0.22), f)


def _landscape(rng, spec):
    """A panorama (tiles horizontally): sky at the top, hills, trees and houses, grass below."""
    h, w = SIZE, 4 * SIZE
    y = (np.arange(h)[:, None] / h) * np.ones((1, w))  # 0 top .. 1 bottom
    img = _mix((0.45, 0.65, 0.92), (0.8, 0.88, 0.96), y / 0.6)
    clouds = np.clip((fractal(rng, h, w, 6, 4) - 0.55) * 3, 0, 1) * np.clip((0.45 - y) / 0.2, 0, 1)
    img = _mix(img, (0.98, 0.98, 0.98), clouds)
    hills = 0.42 + 0.12 * fractal(rng, 1, w, 4, 3)[0]
    img = np.where((y > hills)[..., None], _mix((0.35, 0.48, 0.35), (0.3, 0.42, 0.28), y), img)
    for _ in range(12):  # houses
        cx, hw = rng.random() * w, rng.integers(20, 45)
        top = 0.5 + 0.05 * rng.random()
        xs = (np.arange(w) - cx + w / 2) % w - w / 2
        body = (np.abs(xs)[None, :] < hw) & (y > top) & (y < 0.62)
        roof = (y > top - 0.08 * (1 - np.abs(xs)[None, :] / hw)) & (y <= top) & (np.abs(xs)[None, :] < hw)
        img[body] = rng.random(3) * 0.4 + 0.5
        img[roof] = (0.5, 0.2, 0.15) if rng.random() < 0.6 else (0.3, 0.3, 0.33)
    trees = 0.52 + 0.1 * fractal(rng, 1, w, 32, 3)[0]
    tmask = (y > trees) & (y < 0.66)
    img = np.where(
        tmask[..., None], _mix((0.12, 0.28, 0.1), (0.22, 0.4, 0.16), fractal(rng, h, w, 32, 2)), img
    )
    img = np.where(
        (y >= 0.66)[..., None], _mix((0.3, 0.48, 0.2), (0.38, 0.55, 0.25), fractal(rng, h, w, 32, 3)), img
    )
    return img


_KINDS: dict[str, Callable[[np.random.Generator, dict], np.ndarray]] = {
    "wood": _wood,
    "tiles": _tiles,
    "carpet": _carpet,
    "fabric": _fabric,
    "wallpaper": _wallpaper,
    "plaster": _plaster,
    "marble": _marble,
    "leaves": _leaves,
    "painting": _painting,
    "mirror": _mirror,
    "blinds": _blinds,
    "sky": _sky,
    "grass": _grass,
    "landscape": _landscape,
}
