"""Seeded procedural houses as pure data (no SAPIEN): rooms, doors, windows, furniture, lights.

A house is a rectangle ``[0, width] x [0, depth]`` cut into rooms by guillotine splits. Walls are
centred on the cut lines (``wall_t`` thick); a room's floor ``rect`` is its cell shrunk by half a
wall. Doors are gaps through a wall between two rooms; their floor ``rect`` spans the wall. All
furniture is axis aligned (yaw a multiple of 90 degrees) and is placed in *groups*: one footprint
box in the group's local frame (+y is the group's front, pointing into the room) and several
class-labelled parts made of primitives.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import ndimage

from evl_bench.taxonomy import CLASS_ID

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1
Box3 = tuple[float, float, float, float, float, float]  # x0, y0, z0, x1, y1, z1

ROOM_TYPES = ("living_room", "kitchen", "bedroom", "bathroom", "office", "dining_room", "hallway")
SIZES = ("full", "tiny")
DOOR_HEIGHT = 2.05
GEN_AGENT_RADII = (0.18, 0.22)  # connectivity is checked at both radii on a 5 cm grid
GEN_CELL = 0.05


@dataclass
class Material:
    """Surface appearance; ``texture`` is a textures.py spec, ``tile_m`` metres per repeat (None: stretch)."""

    color: tuple[float, float, float]
    texture: dict | None = None
    tile_m: float | None = 1.0
    roughness: float = 0.8
    specular: float = 0.2
    emission: float = 0.0


@dataclass
class Prim:
    """A primitive in its group's frame. box: size = half extents; cylinder (upright): (r, r, half height)."""

    shape: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    material: str


@dataclass
class Part:
    """A class-labelled piece of a group (rendered as one entity)."""

    cls: str
    kind: str
    prims: list[Prim]


@dataclass
class Group:
    """A placed piece of furniture (with its parts); ``blocks``: its footprint blocks walking."""

    kind: str
    room: int
    x: float
    y: float
    yaw: float
    hx: float
    hy: float
    height: float
    blocks: bool
    parts: list[Part]
    z0: float = 0.0

    def aabb(self) -> Box3:
        """World axis-aligned box of the footprint from z0 to height (yaw is a multiple of 90 deg)."""
        ex, ey = (self.hy, self.hx) if abs(math.sin(self.yaw)) > 0.5 else (self.hx, self.hy)
        return (self.x - ex, self.y - ey, self.z0, self.x + ex, self.y + ey, self.height)


@dataclass
class Room:
    type: str
    cell: Rect
    rect: Rect
    floor: str
    wall: str
    ceiling: str

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.rect
        return (x1 - x0) * (y1 - y0)


@dataclass
class Door:
    """A gap through the wall between rooms a and b; ``axis`` is the wall direction ('x' or 'y')."""

    a: int
    b: int
    axis: str
    rect: Rect
    height: float = DOOR_HEIGHT

    @property
    def width(self) -> float:
        x0, y0, x1, y1 = self.rect
        return x1 - x0 if self.axis == "x" else y1 - y0


@dataclass
class Window:
    """An opening in an exterior wall of ``room``; ``side`` in 'S','N','W','E'; [u0, u1] along the wall."""

    room: int
    side: str
    u0: float
    u1: float
    sill: float
    top: float


@dataclass
class Light:
    position: tuple[float, float, float]
    color: tuple[float, float, float]


@dataclass
class HouseSpec:
    seed: int
    size: str
    width: float
    depth: float
    wall_height: float
    wall_t: float
    rooms: list[Room]
    doors: list[Door]
    windows: list[Window]
    groups: list[Group]
    lights: list[Light]
    ambient: tuple[float, float, float]
    materials: dict[str, Material]
    outside: dict[str, str] = field(default_factory=dict)  # "sky", "ground", "far" -> material

    # -- serialisation ---------------------------------------------------------------------------
    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))

    @classmethod
    def from_json(cls, s: str) -> HouseSpec:
        d = json.loads(s)
        tup = _tuplify
        groups = [
            Group(
                **{k: v for k, v in g.items() if k != "parts"},
                parts=[
                    Part(
                        p["cls"],
                        p["kind"],
                        [
                            Prim(q["shape"], tup(q["center"]), tup(q["size"]), q["material"])
                            for q in p["prims"]
                        ],
                    )
                    for p in g["parts"]
                ],
            )
            for g in d["groups"]
        ]
        return cls(
            seed=d["seed"],
            size=d["size"],
            width=d["width"],
            depth=d["depth"],
            wall_height=d["wall_height"],
            wall_t=d["wall_t"],
            rooms=[Room(**{**r, "cell": tup(r["cell"]), "rect": tup(r["rect"])}) for r in d["rooms"]],
            doors=[Door(**{**x, "rect": tup(x["rect"])}) for x in d["doors"]],
            windows=[Window(**w) for w in d["windows"]],
            groups=groups,
            lights=[Light(tup(li["position"]), tup(li["color"])) for li in d["lights"]],
            ambient=tup(d["ambient"]),
            materials={k: Material(**{**m, "color": tup(m["color"])}) for k, m in d["materials"].items()},
            outside=d["outside"],
        )

    # -- geometry used by navigation ------------------------------------------------------------
    def bounds(self) -> Rect:
        """Outer extent of the house including its walls."""
        return (0.0, 0.0, self.width, self.depth)

    def floor_rects(self) -> list[Rect]:
        """Walkable floor: every room's floor rect, then every door opening's rect."""
        return [r.rect for r in self.rooms] + [d.rect for d in self.doors]

    def footprints(self) -> list[tuple[float, float, float, float, float]]:
        """Oriented 2-D boxes (cx, cy, hx, hy, yaw) of walls (with door gaps) and floor-standing furniture."""
        out = [_rect_to_box(r) for r in self.wall_rects()]
        out += [(g.x, g.y, g.hx, g.hy, g.yaw) for g in self.groups if g.blocks]
        return out

    def wall_rects(self) -> list[Rect]:
        """The wall area (cells minus floor rects) as rects, door gaps removed."""
        out: list[Rect] = []
        for r in self.rooms:
            cx0, cy0, cx1, cy1 = r.cell
            x0, y0, x1, y1 = r.rect
            strips = [
                (cx0, cy0, cx1, y0, "x"),
                (cx0, y1, cx1, cy1, "x"),
                (cx0, y0, x0, y1, "y"),
                (x1, y0, cx1, y1, "y"),
            ]
            for sx0, sy0, sx1, sy1, axis in strips:
                if sx1 - sx0 <= 1e-9 or sy1 - sy0 <= 1e-9:
                    continue
                gaps = [
                    d.rect for d in self.doors if d.axis == axis and _overlap2(d.rect, (sx0, sy0, sx1, sy1))
                ]
                out += _cut_strip((sx0, sy0, sx1, sy1), axis, gaps)
        return out

    def room_at(self, x: float, y: float) -> int | None:
        """Index of the room whose floor rect contains (x, y), or None."""
        for i, r in enumerate(self.rooms):
            x0, y0, x1, y1 = r.rect
            if x0 <= x <= x1 and y0 <= y <= y1:
                return i
        return None

    def classes(self) -> set[str]:
        """The mpcat40 classes present in the house."""
        out = {"wall", "floor", "ceiling"}
        if self.doors:
            out.add("door")
        if self.windows:
            out.add("window")
        out |= {p.cls for g in self.groups for p in g.parts}
        return out

    def summary(self) -> dict:
        area = sum(r.area for r in self.rooms)
        return {
            "seed": self.seed,
            "size": self.size,
            "footprint_m2": round(self.width * self.depth, 1),
            "floor_m2": round(area, 1),
            "rooms": [r.type for r in self.rooms],
            "doors": len(self.doors),
            "windows": len(self.windows),
            "objects": sum(len(g.parts) for g in self.groups),
            "classes": sorted(self.classes(), key=CLASS_ID.__getitem__),
        }


def _tuplify(v):
    return tuple(v) if isinstance(v, list) else v


def _rect_to_box(r: Rect) -> tuple[float, float, float, float, float]:
    x0, y0, x1, y1 = r
    return ((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, 0.0)


def _overlap2(a: Rect, b: Rect, eps: float = 1e-9) -> bool:
    return a[0] < b[2] - eps and b[0] < a[2] - eps and a[1] < b[3] - eps and b[1] < a[3] - eps


def _overlap3(a: Box3, b: Box3, eps: float = 1e-9) -> bool:
    return all(a[i] < b[i + 3] - eps and b[i] < a[i + 3] - eps for i in range(3))


def _cut_strip(strip: Rect, axis: str, gaps: list[Rect]) -> list[Rect]:
    """Remove the gap intervals (along ``axis``) from a wall strip."""
    x0, y0, x1, y1 = strip
    lo, hi = (x0, x1) if axis == "x" else (y0, y1)
    pieces, cur = [], lo
    for g in sorted(gaps):
        g0, g1 = (g[0], g[2]) if axis == "x" else (g[1], g[3])
        if g0 > cur:
            pieces.append((cur, min(g0, hi)))
        cur = max(cur, g1)
    if cur < hi:
        pieces.append((cur, hi))
    return [(a, y0, b, y1) if axis == "x" else (x0, a, x1, b) for a, b in pieces if b - a > 1e-9]


# ------------------------------------------------------------------------------------------------
# Layout: guillotine cuts, room types, doors, windows
# ------------------------------------------------------------------------------------------------


def _split_cells(rng: np.random.Generator, w: float, d: float, n: int, min_dim: float) -> list[Rect]:
    cells: list[Rect] = [(0.0, 0.0, w, d)]
    while len(cells) < n:
        order = sorted(range(len(cells)), key=lambda i: -_area(cells[i]))
        for i in order:
            x0, y0, x1, y1 = cells[i]
            cw, ch = x1 - x0, y1 - y0
            along_x = cw >= ch if abs(cw - ch) > 0.5 else bool(rng.random() < 0.5)
            length = cw if along_x else ch
            if length < 2 * min_dim:
                along_x, length = (not along_x), (ch if along_x else cw)
                if length < 2 * min_dim:
                    continue
            f = rng.uniform(max(0.3, min_dim / length), min(0.7, 1 - min_dim / length))
            cut = round((x0 + f * cw) if along_x else (y0 + f * ch), 2)
            a, b = (
                ((x0, y0, cut, y1), (cut, y0, x1, y1)) if along_x else ((x0, y0, x1, cut), (x0, cut, x1, y1))
            )
            cells[i : i + 1] = [a, b]
            break
        else:
            break
    return cells


def _area(r: Rect) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _shared_edge(a: Rect, b: Rect) -> tuple[str, float, float, float] | None:
    """(axis, fixed coordinate, lo, hi) of the boundary shared by two cells, or None."""
    eps = 1e-6
    for fa, fb, axis in ((a[2], b[0], "y"), (b[2], a[0], "y"), (a[3], b[1], "x"), (b[3], a[1], "x")):
        if abs(fa - fb) < eps:
            lo, hi = (max(a[1], b[1]), min(a[3], b[3])) if axis == "y" else (max(a[0], b[0]), min(a[2], b[2]))
            if hi - lo > eps:
                return axis, fa, lo, hi
    return None


def _assign_types(rng: np.random.Generator, cells: list[Rect], size: str) -> list[str]:
    n = len(cells)
    order = sorted(range(n), key=lambda i: -_area(cells[i]))
    types = [""] * n
    if size == "tiny":
        base = ["living_room", "kitchen", "bathroom"][:n]
        for i, t in zip(order, base, strict=True):
            types[i] = t
        return types
    types[order[0]] = "living_room"
    types[order[-1]] = "bathroom"
    rest = order[1:-1]
    aspect = {i: max(_dims(cells[i])) / min(_dims(cells[i])) for i in rest}
    thin = [i for i in rest if aspect[i] > 2.1 and min(_dims(cells[i])) < 2.6]
    if thin and n >= 6:
        types[thin[0]] = "hallway"
    free = [i for i in rest if not types[i]]
    types[free[0]] = "kitchen"
    caps = {"bedroom": 4, "office": 1, "dining_room": 1, "bathroom": 2}
    for k, i in enumerate(free[1:]):
        left = [t for t, c in caps.items() if types.count(t) < c] or ["bedroom"]
        types[i] = "bedroom" if k == 0 else left[int(rng.integers(0, len(left)))]
    return types


def _dims(r: Rect) -> tuple[float, float]:
    return (r[2] - r[0], r[3] - r[1])


def _plan_doors(rng: np.random.Generator, cells: list[Rect], types: list[str], t: float) -> list[Door] | None:
    n = len(cells)
    edges = {}
    for i in range(n):
        for j in range(i + 1, n):
            e = _shared_edge(cells[i], cells[j])
            if e and e[3] - e[2] - t >= 1.3:
                edges[(i, j)] = e
    # spanning tree from the living room (or a hallway), bathrooms as leaves where possible
    hub = types.index("hallway") if "hallway" in types else types.index("living_room")
    seen, tree = {hub}, []
    while True:
        cand = [(a, b) for (a, b) in edges if (a in seen) != (b in seen)]
        if not cand:
            break
        leafy = [(a, b) for (a, b) in cand if types[a if a in seen else b] != "bathroom"]
        pool = leafy or cand
        a, b = pool[int(rng.integers(0, len(pool)))]
        tree.append((a, b))
        new = b if a in seen else a
        seen.add(new)
    if len(seen) < n:
        return None
    extra = [e for e in edges if e not in tree and "bathroom" not in (types[e[0]], types[e[1]])]
    chosen = tree + [e for e in extra if rng.random() < 0.3]
    doors = []
    for a, b in chosen:
        axis, c, lo, hi = edges[(a, b)]
        lo, hi = lo + t / 2 + 0.15, hi - t / 2 - 0.15
        w = round(float(rng.uniform(0.9, min(1.1, hi - lo))), 2)
        u = round(float(rng.uniform(lo, hi - w)), 2)
        if axis == "x":
            rect = (u, c - t / 2, u + w, c + t / 2)
        else:
            rect = (c - t / 2, u, c + t / 2, u + w)
        doors.append(Door(a, b, axis, rect))
    return doors


def _side_span(rect: Rect, side: str) -> tuple[float, float]:
    x0, y0, x1, y1 = rect
    return (x0, x1) if side in "SN" else (y0, y1)


def _plan_windows(rng: np.random.Generator, rooms: list[Room], w: float, d: float, t: float) -> list[Window]:
    out = []
    for i, r in enumerate(rooms):
        cx0, cy0, cx1, cy1 = r.cell
        ext = [s for s, on in (("S", cy0 == 0), ("N", cy1 == d), ("W", cx0 == 0), ("E", cx1 == w)) if on]
        if r.type == "hallway" and rng.random() < 0.5:
            ext = []
        for side in ext:
            lo, hi = _side_span(r.rect, side)
            length = hi - lo
            if length < 1.4 or (side != ext[0] and rng.random() < 0.4):
                continue
            small = r.type == "bathroom"
            if not small and length < 1.6:
                continue
            ww = float(rng.uniform(0.6, 0.9)) if small else float(rng.uniform(0.9, min(2.0, length - 0.6)))
            count = 2 if (not small and length > 3 * ww + 1.5 and rng.random() < 0.5) else 1
            for k in range(count):
                c = lo + length * (k + 1) / (count + 1) + float(rng.uniform(-0.2, 0.2))
                lo_sill = 1.2 if small else (1.0 if r.type == "kitchen" else 0.75)
                sill = round(float(rng.uniform(lo_sill, lo_sill + 0.2)), 2)
                top = round(float(rng.uniform(1.95, 2.2)), 2)
                out.append(Window(i, side, round(c - ww / 2, 2), round(c + ww / 2, 2), sill, top))
    return out


# ------------------------------------------------------------------------------------------------
# Appearance: palettes and materials
# ------------------------------------------------------------------------------------------------

WOODS = [(0.55, 0.36, 0.2), (0.72, 0.55, 0.36), (0.36, 0.22, 0.13), (0.82, 0.7, 0.52), (0.45, 0.3, 0.22)]
PAINTS = [
    (0.93, 0.91, 0.86), (0.85, 0.88, 0.9), (0.9, 0.84, 0.74), (0.78, 0.84, 0.76), (0.93, 0.86, 0.84),
    (0.82, 0.8, 0.86), (0.96, 0.95, 0.93), (0.7, 0.76, 0.82), (0.88, 0.8, 0.62), (0.74, 0.7, 0.64),
]  # fmt: skip
FABRICS = [
    (0.3, 0.35, 0.45), (0.6, 0.25, 0.22), (0.45, 0.5, 0.35), (0.7, 0.66, 0.58), (0.25, 0.25, 0.28),
    (0.55, 0.45, 0.6), (0.2, 0.4, 0.45), (0.75, 0.55, 0.3), (0.85, 0.85, 0.82), (0.4, 0.28, 0.2),
]  # fmt: skip
TILES = [
    (0.9, 0.9, 0.88),
    (0.75, 0.78, 0.8),
    (0.62, 0.55, 0.48),
    (0.3, 0.32, 0.36),
    (0.82, 0.74, 0.62),
    (0.55, 0.65, 0.7),
]


def _jit(rng: np.random.Generator, c, amount: float = 0.05) -> tuple[float, float, float]:
    return tuple(round(float(np.clip(v + rng.uniform(-amount, amount), 0.02, 0.98)), 3) for v in c)


def _pick(rng: np.random.Generator, seq):
    return seq[int(rng.integers(0, len(seq)))]


class _Palette:
    """Collects the house's materials; names are stable strings so the spec stays compact."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.materials: dict[str, Material] = {}
        self.wood = _jit(rng, _pick(rng, WOODS))
        self.wood2 = _jit(rng, _pick(rng, WOODS))
        self.fabric = _jit(rng, _pick(rng, FABRICS))
        self.fabric2 = _jit(rng, _pick(rng, FABRICS))
        self.accent = _jit(rng, _pick(rng, FABRICS), 0.1)
        self.kitchen = _jit(
            rng,
            _pick(
                rng,
                [
                    (0.95, 0.95, 0.93),
                    (0.3, 0.38, 0.45),
                    (0.55, 0.36, 0.2),
                    (0.5, 0.55, 0.45),
                    (0.2, 0.2, 0.22),
                ],
            ),
        )
        self.countertop = _jit(rng, _pick(rng, [(0.9, 0.9, 0.88), (0.2, 0.2, 0.22), (0.6, 0.55, 0.5)]))
        self.door = _jit(rng, _pick(rng, [(0.95, 0.95, 0.93), *WOODS]))
        self.trim = _jit(rng, (0.95, 0.95, 0.93), 0.03)
        self._n = 0

    def add(self, name: str, m: Material) -> str:
        self.materials.setdefault(name, m)
        return name

    def tex_seed(self) -> int:
        return int(self.rng.integers(0, 2**31 - 1))

    def new(self, prefix: str, m: Material) -> str:
        self._n += 1
        return self.add(f"{prefix}{self._n}", m)

    def wood_mat(self, name: str, color=None, tile: float = 1.2) -> str:
        if name in self.materials:
            return name
        c = color or self.wood
        return self.add(
            name,
            Material(c, {"kind": "wood", "color": c, "seed": self.tex_seed(), "planks": 1}, tile, 0.55, 0.3),
        )

    def fabric_mat(self, name: str, color) -> str:
        if name in self.materials:
            return name
        return self.add(
            name,
            Material(color, {"kind": "fabric", "color": color, "seed": self.tex_seed()}, 0.4, 0.95, 0.05),
        )

    def plain(self, name: str, color, roughness: float = 0.6, specular: float = 0.3) -> str:
        return self.add(name, Material(tuple(color), None, None, roughness, specular))

    def floor_mat(self, room_type: str) -> str:
        rng = self.rng
        if room_type in ("kitchen", "bathroom") or (room_type == "hallway" and rng.random() < 0.4):
            c = _jit(rng, _pick(rng, TILES))
            size = float(_pick(rng, [0.3, 0.4, 0.6]))
            tex = {
                "kind": "tiles",
                "color": c,
                "grout": _jit(rng, (0.55, 0.55, 0.52)),
                "n": 4,
                "seed": self.tex_seed(),
            }
            return self.new("floor", Material(c, tex, 4 * size, 0.35, 0.5))
        if room_type in ("bedroom", "office") and rng.random() < 0.5:
            c = _jit(rng, _pick(rng, FABRICS), 0.08)
            return self.new(
                "floor", Material(c, {"kind": "carpet", "color": c, "seed": self.tex_seed()}, 1.0, 0.98, 0.02)
            )
        c = _jit(rng, _pick(rng, WOODS), 0.06)
        tex = {"kind": "wood", "color": c, "seed": self.tex_seed(), "planks": 6}
        return self.new("floor", Material(c, tex, 1.5, 0.5, 0.35))

    def wall_mat(self, room_type: str) -> str:
        rng = self.rng
        c = _jit(rng, _pick(rng, PAINTS), 0.03)
        if room_type == "bathroom" or (room_type == "kitchen" and rng.random() < 0.5):
            tex = {
                "kind": "tiles",
                "color": c,
                "grout": _jit(rng, (0.7, 0.7, 0.68)),
                "n": 6,
                "seed": self.tex_seed(),
            }
            return self.new("wall", Material(c, tex, 1.2, 0.3, 0.5))
        if room_type in ("bedroom", "living_room", "dining_room", "hallway") and rng.random() < 0.4:
            c2 = _jit(rng, _pick(rng, PAINTS + FABRICS), 0.05)
            tex = {
                "kind": "wallpaper",
                "color": c,
                "color2": c2,
                "pattern": int(rng.integers(0, 3)),
                "seed": self.tex_seed(),
            }
            return self.new("wall", Material(c, tex, 0.6, 0.9, 0.1))
        tex = {"kind": "plaster", "color": c, "seed": self.tex_seed()}
        return self.new("wall", Material(c, tex, 2.0, 0.95, 0.1))


# ------------------------------------------------------------------------------------------------
# Furniture builders: each returns (parts, hx, hy, height) in the group frame (+y = front)
# ------------------------------------------------------------------------------------------------


def _box(x, y, z, hx, hy, hz, mat) -> Prim:
    return Prim(
        "box", (round(x, 4), round(y, 4), round(z, 4)), (round(hx, 4), round(hy, 4), round(hz, 4)), mat
    )


def _cyl(x, y, z, r, hz, mat) -> Prim:
    return Prim(
        "cylinder", (round(x, 4), round(y, 4), round(z, 4)), (round(r, 4), round(r, 4), round(hz, 4)), mat
    )


def _sphere(x, y, z, r, mat) -> Prim:
    return Prim("sphere", (round(x, 4), round(y, 4), round(z, 4)), (round(r, 4),) * 3, mat)


def _prim_bounds(q: Prim) -> Box3:
    (x, y, z), (a, b, c) = q.center, q.size
    return (x - a, y - b, z - c, x + a, y + b, z + c)


def _fit(parts: list[Part]):
    """Recentre parts on their xy bounding box: returns (parts, hx, hy, height) with z from 0 up."""
    bs = np.array([_prim_bounds(q) for p in parts for q in p.prims])
    cx, cy = (bs[:, 0].min() + bs[:, 3].max()) / 2, (bs[:, 1].min() + bs[:, 4].max()) / 2
    hx, hy = (bs[:, 3].max() - bs[:, 0].min()) / 2, (bs[:, 4].max() - bs[:, 1].min()) / 2
    moved = [Part(p.cls, p.kind, [_shift(q, -cx, -cy, 0.0) for q in p.prims]) for p in parts]
    return moved, round(float(hx), 4), round(float(hy), 4), round(float(bs[:, 5].max()), 4)


def _shift(q: Prim, dx: float, dy: float, dz: float) -> Prim:
    x, y, z = q.center
    return Prim(q.shape, (round(x + dx, 4), round(y + dy, 4), round(z + dz, 4)), q.size, q.material)


def _legs(hx, hy, h, r, mat, inset=0.04) -> list[Prim]:
    return [
        _box(sx * (hx - inset), sy * (hy - inset), h / 2, r, r, h / 2, mat)
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]


def _table(hx, hy, h, wood, legmat=None) -> list[Prim]:
    return [_box(0, 0, h - 0.02, hx, hy, 0.02, wood)] + _legs(hx, hy, h - 0.04, 0.025, legmat or wood)


def _chair(mat, seatmat, ox=0.0, oy=0.0, facing=1) -> Part:
    """A chair centred at (ox, oy) whose seat faces +y if facing=1 (back on the -y side)."""
    by = oy - facing * 0.2
    prims = [_box(ox, oy, 0.45, 0.21, 0.21, 0.025, seatmat)] + [
        _box(ox + sx * 0.18, oy + sy * 0.18, 0.215, 0.02, 0.02, 0.215, mat)
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]
    prims.append(_box(ox, by, 0.72, 0.21, 0.02, 0.25, mat))
    return Part("chair", "chair", prims)


def _books(pal: _Palette, x0: float, x1: float, y: float, z: float, depth: float) -> list[Prim]:
    rng, prims, x = pal.rng, [], x0
    while x < x1 - 0.05:
        w = float(rng.uniform(0.02, 0.05))
        h = float(rng.uniform(0.15, 0.28))
        if rng.random() < 0.15:
            x += float(rng.uniform(0.05, 0.15))
            continue
        c = _jit(rng, _pick(rng, FABRICS + PAINTS), 0.1)
        prims.append(
            _box(
                x + w / 2,
                y,
                z + h / 2,
                w / 2,
                depth,
                h / 2,
                pal.plain(f"book{int(rng.integers(0, 8))}", c, 0.7),
            )
        )
        x += w + 0.003
    return prims


def b_sofa(pal: _Palette, w: float):
    d, fab = 0.9, pal.fabric_mat("sofa", pal.fabric)
    hx, hy = w / 2, d / 2
    sofa = [
        _box(0, 0.03, 0.22, hx - 0.12, hy - 0.05, 0.2, fab),
        _box(0, -hy + 0.1, 0.45, hx, 0.1, 0.4, fab),
        _box(-hx + 0.1, 0.03, 0.32, 0.1, hy - 0.05, 0.3, fab),
        _box(hx - 0.1, 0.03, 0.32, 0.1, hy - 0.05, 0.3, fab),
    ]
    cmat = pal.fabric_mat("cushion", pal.accent)
    n = max(2, int((w - 0.3) / 0.55))
    cush = [
        _box(-hx + 0.2 + (k + 0.5) * (w - 0.4) / n, -hy + 0.27, 0.62, 0.2, 0.07, 0.2, cmat) for k in range(n)
    ]
    return _fit([Part("sofa", "sofa", sofa), Part("cushion", "cushion", cush)])


def b_armchair(pal: _Palette):
    fab = pal.fabric_mat("armchair", pal.fabric2)
    p = [
        _box(0, 0.03, 0.22, 0.28, 0.35, 0.2, fab),
        _box(0, -0.32, 0.5, 0.4, 0.08, 0.45, fab),
        _box(-0.32, 0.03, 0.33, 0.08, 0.37, 0.3, fab),
        _box(0.32, 0.03, 0.33, 0.08, 0.37, 0.3, fab),
    ]
    return _fit([Part("chair", "armchair", p)])


def b_coffee_table(pal: _Palette, hx: float, hy: float):
    wood = pal.wood_mat("wood2", pal.wood2)
    parts = [Part("table", "coffee_table", _table(hx, hy, 0.42, wood))]
    parts.append(
        Part(
            "objects",
            "magazine",
            [
                _box(
                    hx * 0.3,
                    0,
                    0.425,
                    0.12,
                    0.16,
                    0.008,
                    pal.plain("paper", _jit(pal.rng, (0.8, 0.3, 0.3), 0.2)),
                )
            ],
        )
    )
    return _fit(parts)


def b_tv_stand(pal: _Palette, w: float):
    wood = pal.wood_mat("wood", pal.wood)
    black = pal.plain("black", (0.04, 0.04, 0.05), 0.2, 0.6)
    screen = pal.add("screen", Material((0.03, 0.04, 0.06), None, None, 0.1, 0.8, 0.02))
    hx, hy = w / 2, 0.22
    tvw = min(w - 0.2, 1.4) / 2
    parts = [
        Part("cabinet", "tv_stand", [_box(0, 0, 0.25, hx, hy, 0.25, wood)]),
        Part(
            "tv_monitor",
            "tv",
            [
                _box(0, -0.05, 0.52, 0.15, 0.08, 0.02, black),
                _box(0, -0.05, 0.55 + tvw * 0.6, tvw, 0.03, tvw * 0.58, screen),
            ],
        ),
    ]
    return _fit(parts)


def b_shelf(pal: _Palette, w: float, h: float, d: float = 0.18):
    wood = pal.wood_mat("shelfwood", pal.wood2)
    hx, hy = w / 2, d
    n = max(3, int(h / 0.38))
    p = [
        _box(-hx + 0.015, 0, h / 2, 0.015, hy, h / 2, wood),
        _box(hx - 0.015, 0, h / 2, 0.015, hy, h / 2, wood),
    ]
    p.append(_box(0, -hy + 0.01, h / 2, hx, 0.01, h / 2, wood))
    books: list[Prim] = []
    for k in range(n + 1):
        z = 0.02 + k * (h - 0.04) / n
        p.append(_box(0, 0, z, hx - 0.03, hy, 0.015, wood))
        if k < n and pal.rng.random() < 0.8:
            books += _books(pal, -hx + 0.04, hx - 0.04, -0.02, z + 0.015, hy * 0.75)
    parts = [Part("shelving", "bookshelf", p)]
    if books:
        parts.append(Part("objects", "books", books))
    return _fit(parts)


def b_plant(pal: _Palette):
    rng = pal.rng
    pot = pal.plain("pot", _jit(rng, _pick(rng, [(0.7, 0.4, 0.3), (0.9, 0.9, 0.88), (0.2, 0.2, 0.22)])), 0.5)
    leaf = pal.add(
        "leaf",
        Material(
            _jit(rng, (0.2, 0.42, 0.18), 0.08), {"kind": "leaves", "seed": pal.tex_seed()}, 0.3, 0.8, 0.1
        ),
    )
    h = float(rng.uniform(0.7, 1.4))
    p = [
        _cyl(0, 0, 0.17, 0.17, 0.17, pot),
        _cyl(0, 0, h * 0.45, 0.02, h * 0.3, pal.plain("stem", (0.3, 0.22, 0.1))),
    ]
    for _ in range(5):
        r = float(rng.uniform(0.12, 0.2))
        p.append(
            _sphere(
                float(rng.uniform(-0.1, 0.1)),
                float(rng.uniform(-0.1, 0.1)),
                float(rng.uniform(h * 0.55, h * 0.9)),
                r,
                leaf,
            )
        )
    return _fit([Part("plant", "plant", p)])


def b_floor_lamp(pal: _Palette):
    shade = pal.add("shade", Material((0.95, 0.9, 0.78), None, None, 0.9, 0.1, 0.35))
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    p = [
        _cyl(0, 0, 0.015, 0.15, 0.015, metal),
        _cyl(0, 0, 0.75, 0.015, 0.72, metal),
        _cyl(0, 0, 1.5, 0.2, 0.13, shade),
    ]
    return _fit([Part("lighting", "floor_lamp", p)])


def b_fireplace(pal: _Palette):
    stone = pal.add(
        "stone",
        Material(
            (0.6, 0.58, 0.55),
            {
                "kind": "tiles",
                "color": (0.62, 0.6, 0.56),
                "grout": (0.4, 0.4, 0.4),
                "n": 3,
                "seed": pal.tex_seed(),
            },
            0.8,
            0.9,
            0.1,
        ),
    )
    soot = pal.plain("soot", (0.05, 0.04, 0.04), 0.9, 0.0)
    p = [
        _box(-0.55, 0, 0.5, 0.2, 0.22, 0.5, stone), _box(0.55, 0, 0.5, 0.2, 0.22, 0.5, stone),
        _box(0, 0, 0.9, 0.75, 0.22, 0.1, stone), _box(0, 0, 1.03, 0.85, 0.26, 0.03, stone),
        _box(0, -0.1, 0.4, 0.36, 0.12, 0.4, soot), _box(0, 0, 0.04, 0.75, 0.22, 0.04, stone),
    ]  # fmt: skip
    return _fit([Part("fireplace", "fireplace", p)])


def b_counter(pal: _Palette, w: float, with_sink: bool, with_stove: bool):
    cab = pal.add(
        "kcab",
        Material(
            pal.kitchen,
            {"kind": "wood", "color": pal.kitchen, "seed": pal.tex_seed(), "planks": 1},
            0.8,
            0.5,
            0.3,
        ),
    )
    top = pal.add(
        "ktop",
        Material(
            pal.countertop,
            {"kind": "marble", "color": pal.countertop, "seed": pal.tex_seed()},
            1.0,
            0.25,
            0.6,
        ),
    )
    steel = pal.plain("steel", (0.7, 0.72, 0.74), 0.25, 0.9)
    hx, hy = w / 2, 0.31
    parts = [Part("cabinet", "base_cabinet", [_box(0, -0.02, 0.44, hx, hy - 0.02, 0.44, cab)])]
    handles = [
        _box(-hx + (k + 0.5) * w / max(1, int(w / 0.6)), hy, 0.75, 0.06, 0.01, 0.01, steel)
        for k in range(max(1, int(w / 0.6)))
    ]
    parts[0].prims += handles
    parts.append(Part("counter", "countertop", [_box(0, 0, 0.9, hx, hy, 0.02, top)]))
    if with_sink:
        sx = -hx * 0.4
        parts.append(
            Part(
                "sink",
                "kitchen_sink",
                [
                    _box(sx, 0.0, 0.925, 0.3, 0.22, 0.006, steel),
                    _box(sx, -0.18, 1.0, 0.015, 0.015, 0.09, steel),
                ],
            )
        )
    if with_stove:
        black = pal.plain("black", (0.04, 0.04, 0.05), 0.2, 0.6)
        sx = hx * 0.45
        burners = [_cyl(sx + bx, by, 0.93, 0.08, 0.006, steel) for bx in (-0.15, 0.15) for by in (-0.1, 0.12)]
        parts.append(Part("appliances", "stove", [_box(sx, 0, 0.922, 0.3, 0.28, 0.004, black)] + burners))
    return _fit(parts)


def b_upper_cabinet(pal: _Palette, w: float):
    cab = "kcab" if "kcab" in pal.materials else pal.wood_mat("wood", pal.wood)
    return _fit([Part("cabinet", "wall_cabinet", [_box(0, 0, 0.35, w / 2, 0.17, 0.35, cab)])])


def b_fridge(pal: _Palette):
    c = pal.plain(
        "fridge",
        _jit(pal.rng, _pick(pal.rng, [(0.9, 0.9, 0.9), (0.7, 0.72, 0.74), (0.15, 0.15, 0.16)]), 0.03),
        0.3,
        0.7,
    )
    steel = pal.plain("steel", (0.7, 0.72, 0.74), 0.25, 0.9)
    p = [
        _box(0, 0, 0.9, 0.34, 0.33, 0.9, c),
        _box(0, 0.335, 1.2, 0.34, 0.005, 0.005, steel),
        _box(-0.28, 0.34, 0.9, 0.01, 0.015, 0.2, steel),
    ]
    return _fit([Part("appliances", "fridge", p)])


def b_island(pal: _Palette, w: float):
    parts, hx, hy, h = b_counter(pal, w, False, False)
    parts[0].prims = [_box(0, 0, 0.44, hx - 0.15, hy - 0.05, 0.44, "kcab")]
    parts[1].prims = [_box(0, 0, 0.9, hx, hy + 0.1, 0.02, "ktop")]
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    stools = []
    n = max(1, int(w / 0.6))
    for k in range(n):
        sx = -hx + (k + 0.5) * w / n
        stools += [
            _cyl(sx, hy + 0.35, 0.66, 0.17, 0.025, pal.fabric_mat("stoolseat", pal.accent)),
            _cyl(sx, hy + 0.35, 0.33, 0.025, 0.32, metal),
        ]
    parts.append(Part("stool", "bar_stool", stools))
    return _fit(parts)


def b_dining(pal: _Palette, hx: float, hy: float):
    wood = pal.wood_mat("wood2", pal.wood2)
    parts = [Part("table", "dining_table", _table(hx, hy, 0.75, wood))]
    seat = pal.fabric_mat("seat", pal.fabric2)
    n = max(1, int(2 * hx / 0.6))
    for k in range(n):
        x = -hx + (k + 0.5) * 2 * hx / n
        parts.append(_chair(wood, seat, x, -hy - 0.1, 1))
        parts.append(_chair(wood, seat, x, hy + 0.1, -1))
    bowl = pal.plain("bowl", _jit(pal.rng, (0.85, 0.8, 0.7), 0.15), 0.3, 0.6)
    parts.append(Part("objects", "bowl", [_cyl(0, 0, 0.79, 0.14, 0.04, bowl)]))
    return _fit(parts)


def b_bed(pal: _Palette, w: float):
    wood = pal.wood_mat("wood", pal.wood)
    sheet = pal.fabric_mat("sheet", _jit(pal.rng, (0.92, 0.92, 0.9), 0.05))
    blanket = pal.fabric_mat("blanket", pal.fabric)
    hx, hy = w / 2, 1.05
    bed = [
        _box(0, 0, 0.18, hx, hy, 0.14, wood), _box(0, 0.02, 0.42, hx - 0.04, hy - 0.05, 0.1, sheet),
        _box(0, 0.3, 0.53, hx - 0.02, hy - 0.32, 0.02, blanket), _box(0, -hy + 0.04, 0.55, hx, 0.04, 0.5, wood),
    ]  # fmt: skip
    pil = pal.fabric_mat("pillow", _jit(pal.rng, (0.95, 0.95, 0.93), 0.04))
    n = 2 if w > 1.2 else 1
    pillows = [
        _box(-hx + (k + 0.5) * w / n, -hy + 0.3, 0.56, min(0.32, w / n / 2 - 0.06), 0.16, 0.06, pil)
        for k in range(n)
    ]
    return _fit([Part("bed", "bed", bed), Part("cushion", "pillow", pillows)])


def b_drawers(pal: _Palette, w: float, h: float, kind: str):
    wood = pal.wood_mat("wood", pal.wood)
    knob = pal.plain("knob", (0.75, 0.65, 0.4), 0.3, 0.9)
    hx, hy = w / 2, 0.22
    n = max(2, int(h / 0.25))
    p = [_box(0, 0, h / 2, hx, hy, h / 2, wood)]
    for k in range(n):
        z = (k + 0.5) * h / n
        p += [
            _box(0, hy + 0.005, z, hx - 0.03, 0.005, h / n / 2 - 0.015, wood),
            _box(0, hy + 0.015, z, 0.04, 0.01, 0.01, knob),
        ]
    parts = [Part("chest_of_drawers", kind, p)]
    if kind == "nightstand":
        lamp = pal.add("shade", Material((0.95, 0.9, 0.78), None, None, 0.9, 0.1, 0.35))
        parts.append(
            Part(
                "lighting",
                "table_lamp",
                [_cyl(0, 0, h + 0.15, 0.02, 0.15, knob), _cyl(0, 0, h + 0.3, 0.12, 0.09, lamp)],
            )
        )
    return _fit(parts)


def b_wardrobe(pal: _Palette, w: float):
    wood = pal.wood_mat("wood2", pal.wood2)
    knob = pal.plain("knob", (0.75, 0.65, 0.4), 0.3, 0.9)
    hx, hy = w / 2, 0.3
    p = [
        _box(0, 0, 1.0, hx, hy, 1.0, wood),
        _box(0, hy + 0.003, 1.0, 0.004, 0.004, 0.95, pal.plain("seam", (0.1, 0.08, 0.06))),
    ]
    p += [_box(s * 0.06, hy + 0.015, 1.0, 0.01, 0.012, 0.12, knob) for s in (-1, 1)]
    return _fit([Part("furniture", "wardrobe", p)])


def b_clothes_rack(pal: _Palette):
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    p = [_box(s * 0.45, 0, 0.8, 0.015, 0.015, 0.8, metal) for s in (-1, 1)] + [
        _box(0, 0, 1.6, 0.46, 0.012, 0.012, metal)
    ]
    p += [_box(s * 0.45, 0, 0.02, 0.02, 0.25, 0.02, metal) for s in (-1, 1)]
    clothes = []
    for k in range(6):
        c = _jit(pal.rng, _pick(pal.rng, FABRICS), 0.1)
        clothes.append(_box(-0.35 + k * 0.14, 0, 1.22, 0.05, 0.2, 0.35, pal.fabric_mat(f"cloth{k % 3}", c)))
    return _fit([Part("furniture", "clothes_rack", p), Part("clothes", "hanging_clothes", clothes)])


def b_toilet(pal: _Palette):
    por = pal.plain("porcelain", (0.95, 0.95, 0.94), 0.15, 0.7)
    p = [
        _box(0, 0.08, 0.2, 0.18, 0.24, 0.2, por),
        _box(0, 0.1, 0.41, 0.2, 0.26, 0.015, por),
        _box(0, -0.22, 0.6, 0.2, 0.09, 0.2, por),
    ]
    return _fit([Part("toilet", "toilet", p)])


def b_vanity(pal: _Palette, w: float):
    wood = pal.wood_mat("vanity", pal.wood2)
    por = pal.plain("porcelain", (0.95, 0.95, 0.94), 0.15, 0.7)
    steel = pal.plain("steel", (0.7, 0.72, 0.74), 0.25, 0.9)
    hx, hy = w / 2, 0.25
    parts = [
        Part("cabinet", "vanity", [_box(0, 0, 0.4, hx, hy, 0.4, wood)]),
        Part(
            "sink",
            "basin",
            [_box(0, 0.02, 0.84, 0.25, 0.2, 0.04, por), _box(0, -0.18, 0.94, 0.012, 0.012, 0.08, steel)],
        ),
    ]
    return _fit(parts)


def b_bathtub(pal: _Palette, w: float):
    por = pal.plain("porcelain", (0.95, 0.95, 0.94), 0.15, 0.7)
    inner = pal.plain("tubinner", (0.85, 0.88, 0.9), 0.1, 0.8)
    hx, hy = w / 2, 0.38
    p = [_box(0, 0, 0.27, hx, hy, 0.27, por), _box(0, 0, 0.545, hx - 0.07, hy - 0.07, 0.005, inner)]
    return _fit([Part("bathtub", "bathtub", p)])


def b_shower(pal: _Palette):
    tray = pal.plain("porcelain", (0.95, 0.95, 0.94), 0.15, 0.7)
    glass = pal.add("glass", Material((0.72, 0.8, 0.82), None, None, 0.05, 0.9))
    steel = pal.plain("steel", (0.7, 0.72, 0.74), 0.25, 0.9)
    p = [
        _box(0, 0, 0.04, 0.45, 0.45, 0.04, tray),
        _box(0, 0.44, 1.05, 0.45, 0.01, 0.97, glass),
        _box(0.44, 0, 1.05, 0.01, 0.45, 0.97, glass),
    ]
    p += [_box(0, -0.42, 1.2, 0.012, 0.012, 0.8, steel), _cyl(0, -0.35, 1.95, 0.08, 0.01, steel)]
    return _fit([Part("shower", "shower", p)])


def b_desk(pal: _Palette, w: float):
    wood = pal.wood_mat("deskwood", pal.wood2)
    black = pal.plain("black", (0.04, 0.04, 0.05), 0.2, 0.6)
    screen = pal.add("screen", Material((0.03, 0.04, 0.06), None, None, 0.1, 0.8, 0.02))
    hx, hy = w / 2, 0.35
    parts = [Part("table", "desk", _table(hx, hy, 0.74, wood))]
    parts.append(
        Part(
            "tv_monitor",
            "monitor",
            [_box(0, -0.15, 0.75, 0.1, 0.08, 0.01, black), _box(0, -0.17, 0.97, 0.28, 0.02, 0.17, screen)],
        )
    )
    parts.append(Part("objects", "keyboard", [_box(0, 0.05, 0.745, 0.22, 0.07, 0.008, black)]))
    chair = _chair(black, pal.fabric_mat("office_seat", pal.fabric2), 0, hy + 0.12, -1)
    parts.append(chair)
    return _fit(parts)


def b_whiteboard(pal: _Palette, w: float):
    board = pal.plain("board", (0.97, 0.97, 0.97), 0.2, 0.5)
    frame = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    p = [
        _box(0, 0.012, 0.47, w / 2 + 0.02, 0.012, 0.47, frame),
        _box(0, 0.017, 0.47, w / 2, 0.012, 0.45, board),
    ]
    return _fit([Part("board_panel", "whiteboard", p)])


def b_gym(pal: _Palette):
    black = pal.plain("black", (0.04, 0.04, 0.05), 0.2, 0.6)
    pad = pal.fabric_mat("gympad", pal.accent)
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    p = [_box(0, 0, 0.05, 0.35, 0.8, 0.05, black), _box(0, 0.05, 0.12, 0.25, 0.7, 0.015, pad)]
    p += [_box(s * 0.33, -0.7, 0.6, 0.02, 0.02, 0.55, metal) for s in (-1, 1)] + [
        _box(0, -0.7, 1.15, 0.35, 0.08, 0.03, black)
    ]
    return _fit([Part("gym_equipment", "treadmill", p)])


def b_bench(pal: _Palette, w: float):
    wood = pal.wood_mat("wood", pal.wood)
    pad = pal.fabric_mat("benchpad", pal.fabric2)
    p = [_box(0, 0, 0.42, w / 2, 0.2, 0.04, pad)] + _legs(w / 2, 0.2, 0.38, 0.025, wood)
    return _fit([Part("seating", "bench", p)])


def b_console(pal: _Palette, w: float):
    wood = pal.wood_mat("wood", pal.wood)
    vase = pal.plain("vase", _jit(pal.rng, (0.3, 0.45, 0.6), 0.2), 0.2, 0.7)
    parts = [
        Part(
            "furniture",
            "console",
            _table(w / 2, 0.18, 0.8, wood) + [_box(0, 0, 0.2, w / 2 - 0.04, 0.16, 0.01, wood)],
        )
    ]
    parts.append(Part("objects", "vase", [_cyl(w / 4, 0, 0.92, 0.06, 0.12, vase)]))
    return _fit(parts)


def b_basket(pal: _Palette):
    wick = pal.add(
        "wicker",
        Material(
            (0.7, 0.55, 0.35),
            {"kind": "fabric", "color": (0.7, 0.55, 0.35), "seed": pal.tex_seed()},
            0.15,
            0.9,
            0.1,
        ),
    )
    return _fit([Part("misc", "laundry_basket", [_box(0, 0, 0.25, 0.22, 0.17, 0.25, wick)])])


def b_stairs(pal: _Palette, length: float, height: float):
    wood = pal.wood_mat("stairwood", pal.wood)
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    n = int(height / 0.18)
    run = length / n
    hx, hy = 0.45, length / 2
    steps = [
        _box(0, -hy + (k + 0.5) * run, (k + 1) * 0.18 / 2, hx, run / 2, (k + 1) * 0.18 / 2, wood)
        for k in range(n)
    ]
    rail = [
        _box(hx - 0.03, -hy + (k + 0.5) * run, (k + 1) * 0.18 + 0.45, 0.012, 0.012, 0.45, metal)
        for k in range(0, n, 2)
    ]
    rail += [
        _box(hx - 0.03, -hy + (k + 0.5) * run, (k + 1) * 0.18 + 0.9, 0.02, run / 2 + 0.01, 0.02, metal)
        for k in range(n)
    ]
    return _fit([Part("stairs", "stairs", steps), Part("railing", "railing", rail)])


# wall decorations (no footprint): their frame origin is on the wall, +y into the room, z = centre height
def b_picture(pal: _Palette, w: float, h: float):
    frame = pal.plain(
        "pframe",
        _jit(pal.rng, _pick(pal.rng, [(0.1, 0.1, 0.1), (0.8, 0.7, 0.4), (0.95, 0.95, 0.95), pal.wood])),
        0.5,
    )
    art = pal.new(
        "art", Material((0.6, 0.6, 0.6), {"kind": "painting", "seed": pal.tex_seed()}, None, 0.7, 0.2)
    )
    p = [
        _box(0, 0.015, h / 2, w / 2, 0.015, h / 2, frame),
        _box(0, 0.032, h / 2, w / 2 - 0.04, 0.003, h / 2 - 0.04, art),
    ]
    return _fit([Part("picture", "picture", p)])


def b_mirror(pal: _Palette, w: float, h: float):
    glass = pal.add("mirror", Material((0.75, 0.8, 0.82), {"kind": "mirror", "seed": 0}, None, 0.02, 1.0))
    frame = pal.plain("mframe", (0.8, 0.78, 0.74), 0.4)
    p = [
        _box(0, 0.01, h / 2, w / 2, 0.01, h / 2, frame),
        _box(0, 0.022, h / 2, w / 2 - 0.03, 0.003, h / 2 - 0.03, glass),
    ]
    return _fit([Part("mirror", "mirror", p)])


def b_towel(pal: _Palette):
    steel = pal.plain("steel", (0.7, 0.72, 0.74), 0.25, 0.9)
    t = pal.fabric_mat("towel", _jit(pal.rng, _pick(pal.rng, FABRICS + PAINTS), 0.08))
    p = [_box(0, 0.05, 0.5, 0.3, 0.012, 0.012, steel), _box(0, 0.05, 0.25, 0.25, 0.025, 0.25, t)]
    return _fit([Part("towel", "towel", p)])


# ------------------------------------------------------------------------------------------------
# Placement
# ------------------------------------------------------------------------------------------------


class _Placer:
    """Places groups in rooms without overlaps, keeping door approaches and a connected floor free."""

    def __init__(self, spec: HouseSpec, rng: np.random.Generator):
        self.spec, self.rng = spec, rng
        self.checks = 0
        self.boxes: list[Box3] = []  # placed groups
        self.keepout: list[Box3] = []  # door approaches, window fronts, front clearances
        h = spec.wall_height
        for d in spec.doors:
            x0, y0, x1, y1 = d.rect
            if d.axis == "x":
                self.keepout.append((x0 - 0.1, y0 - 1.0, 0.0, x1 + 0.1, y1 + 1.0, h))
            else:
                self.keepout.append((x0 - 1.0, y0 - 0.1, 0.0, x1 + 1.0, y1 + 0.1, h))
        for w in spec.windows:
            x0, y0, x1, y1 = _wall_band(spec.rooms[w.room].rect, w.side, w.u0, w.u1, 0.3)
            self.keepout.append((x0, y0, w.sill, x1, y1, h))
        b = spec.bounds()
        self.nx, self.ny = int(math.ceil(b[2] / GEN_CELL)), int(math.ceil(b[3] / GEN_CELL))
        xs = (np.arange(self.nx) + 0.5) * GEN_CELL
        ys = (np.arange(self.ny) + 0.5) * GEN_CELL
        self.X, self.Y = np.meshgrid(xs, ys, indexing="ij")
        floor = np.zeros((self.nx, self.ny), bool)
        for r in spec.floor_rects():
            floor[_cells(r)] = True
        self.free = {r: floor.copy() for r in GEN_AGENT_RADII}
        for box in spec.footprints():  # no furniture yet: walls are all that blocks
            self._carve(self.free, box)

    def _carve(self, free: dict, box) -> None:
        """Clear (in place) the cells within agent radius of an oriented box, on each radius' grid."""
        cx, cy, hx, hy, yaw = box
        for r, m in free.items():
            reach = math.hypot(hx, hy) + r
            i0, i1 = max(0, int((cx - reach) / GEN_CELL)), min(self.nx, int((cx + reach) / GEN_CELL) + 2)
            j0, j1 = max(0, int((cy - reach) / GEN_CELL)), min(self.ny, int((cy + reach) / GEN_CELL) + 2)
            win = np.s_[i0:i1, j0:j1]
            m[win] &= _box_distance(self.X[win], self.Y[win], box) > r

    def connected_with(self, g: Group) -> dict | None:
        """Free masks after adding g, or None if the walkable floor would split (4-connected, as NavGrid)."""
        self.checks += 1
        new = {r: m.copy() for r, m in self.free.items()}
        self._carve(new, (g.x, g.y, g.hx, g.hy, g.yaw))
        for m in new.values():
            if ndimage.label(m)[1] != 1:
                return None
        return new

    def try_place(self, g: Group, front_clear: float = 0.0) -> bool:
        box = g.aabb()
        if any(_overlap3(box, o) for o in self.boxes + self.keepout):
            return False
        front = _front_box(g, front_clear) if front_clear > 0 else None
        if front and any(_overlap3(front, o) for o in self.boxes):
            return False
        if g.blocks:
            masks = self.connected_with(g)
            if masks is None:
                return False
            self.free = masks
        self.boxes.append(box)
        if front:
            self.keepout.append(front)
        self.spec.groups.append(g)
        return True

    def against_wall(
        self, room: int, built, z0: float = 0.0, sides=None, front_clear=0.0, tries=12, blocks=True, u=None
    ) -> bool:
        """Place a group with its back to a wall: candidate offsets every 10 cm on the given sides, in
        random order; ``tries`` bounds the number of (costly) connectivity checks."""
        parts, hx, hy, height = built
        rect = self.spec.rooms[room].rect
        cands = []
        for side in sides or "SNWE":
            lo, hi = _side_span(rect, side)
            if hi - lo < 2 * hx + 0.02:
                continue
            a, b = lo + hx + 0.01, hi - hx - 0.01
            us = [min(max(u, a), b)] if u is not None else list(np.arange(a, b, 0.1)) + [b]
            cands += [(side, round(float(c), 3)) for c in us]
        budget = self.checks + tries
        for k in self.rng.permutation(len(cands)):
            if self.checks >= budget:
                break
            side, c = cands[k]
            g = _wall_group(self.spec, room, side, c, built, blocks, gap=0.005)
            if z0:
                g.parts, g.z0, g.height = _lift(parts, z0), z0, round(z0 + height, 4)
            if self.try_place(g, front_clear):
                return True
        return False

    def free_standing(
        self, room: int, built, margin: float = 0.7, tries=12, yaw: float | None = None
    ) -> bool:
        parts, hx, hy, height = built
        x0, y0, x1, y1 = self.spec.rooms[room].rect
        for _ in range(tries):
            a = float(yaw if yaw is not None else _pick(self.rng, [0.0, math.pi / 2]))
            ex, ey = (hy, hx) if abs(math.sin(a)) > 0.5 else (hx, hy)
            if x1 - x0 < 2 * (ex + margin) or y1 - y0 < 2 * (ey + margin):
                continue
            x = float(self.rng.uniform(x0 + ex + margin, x1 - ex - margin))
            y = float(self.rng.uniform(y0 + ey + margin, y1 - ey - margin))
            g = Group(parts[0].kind, room, round(x, 4), round(y, 4), a, hx, hy, height, True, parts)
            if self.try_place(g):
                return True
        return False


def _lift(parts: list[Part], dz: float) -> list[Part]:
    return [Part(p.cls, p.kind, [_shift(q, 0.0, 0.0, dz) for q in p.prims]) for p in parts]


def _front_box(g: Group, depth: float) -> Box3:
    c, s = math.cos(g.yaw), math.sin(g.yaw)
    fx, fy = -s, c  # local +y in world
    cx, cy = g.x + fx * (g.hy + depth / 2), g.y + fy * (g.hy + depth / 2)
    ex, ey = (depth / 2, g.hx) if abs(s) > 0.5 else (g.hx, depth / 2)
    return (cx - ex, cy - ey, 0.0, cx + ex, cy + ey, 1.0)


def _wall_band(rect: Rect, side: str, u0: float, u1: float, depth: float) -> Rect:
    x0, y0, x1, y1 = rect
    return {
        "S": (u0, y0, u1, y0 + depth),
        "N": (u0, y1 - depth, u1, y1),
        "W": (x0, u0, x0 + depth, u1),
        "E": (x1 - depth, u0, x1, u1),
    }[side]


def _cells(r: Rect):
    """Index slices of the generator grid cells whose centres lie in the rect."""
    i0, i1 = math.ceil(r[0] / GEN_CELL - 0.5 - 1e-9), math.floor(r[2] / GEN_CELL - 0.5 + 1e-9)
    j0, j1 = math.ceil(r[1] / GEN_CELL - 0.5 - 1e-9), math.floor(r[3] / GEN_CELL - 0.5 + 1e-9)
    return np.s_[max(i0, 0) : i1 + 1, max(j0, 0) : j1 + 1]


def _box_distance(X, Y, box) -> np.ndarray:
    """Euclidean distance from points to an oriented box (cx, cy, hx, hy, yaw); 0 inside."""
    cx, cy, hx, hy, yaw = box
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = X - cx, Y - cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    return np.hypot(np.maximum(np.abs(u) - hx, 0.0), np.maximum(np.abs(v) - hy, 0.0))


# ------------------------------------------------------------------------------------------------
# Furnishing per room type
# ------------------------------------------------------------------------------------------------


def _furnish(pl: _Placer, pal: _Palette, i: int, tiny: bool) -> None:
    spec, rng = pl.spec, pal.rng
    room = spec.rooms[i]
    x0, y0, x1, y1 = room.rect
    long_side = max(x1 - x0, y1 - y0)
    u = rng.uniform
    t = room.type

    def wall_deco(built, z, tries=8):
        return pl.against_wall(i, built, z0=z - built[3] / 2, blocks=False, tries=tries)

    if t == "living_room":
        sw = round(float(u(1.6, max(1.6, min(2.4, long_side - 1.0)))), 2)
        for w in sorted({sw, 1.6, 1.2}, reverse=True):
            if pl.against_wall(i, b_sofa(pal, w), front_clear=0.8, tries=12):
                break
        pl.free_standing(i, b_coffee_table(pal, 0.5, 0.3), margin=0.9)
        pl.against_wall(i, b_tv_stand(pal, round(float(u(1.2, 1.8)), 2)), front_clear=1.0)
        if not tiny:
            if rng.random() < 0.6:
                pl.against_wall(i, b_armchair(pal), front_clear=0.5)
            if rng.random() < 0.45:
                pl.against_wall(i, b_fireplace(pal), front_clear=0.8)
            pl.against_wall(
                i, b_shelf(pal, round(float(u(0.8, 1.4)), 2), round(float(u(1.5, 2.0)), 2)), front_clear=0.6
            )
            pl.against_wall(i, b_floor_lamp(pal))
            if room.area > 22 and rng.random() < 0.5:
                _corner_columns(pl, pal, i)
        pl.against_wall(i, b_plant(pal))
        wall_deco(b_picture(pal, round(float(u(0.6, 1.2)), 2), round(float(u(0.5, 0.8)), 2)), 1.6)
    elif t == "kitchen":
        w0 = round(float(max(1.4, min(long_side - 1.2, u(2.0, 3.4)))), 2)
        side = "SN"[int(rng.integers(0, 2))] if x1 - x0 >= y1 - y0 else "WE"[int(rng.integers(0, 2))]
        for w, sides in ((w0, side), (w0, "SNWE"), (1.4, "SNWE"), (1.0, "SNWE")):
            if pl.against_wall(i, b_counter(pal, w, True, w >= 1.4), sides=sides, front_clear=1.0, tries=12):
                g = spec.groups[-1]
                upper = b_upper_cabinet(pal, round(w * 0.8, 2))
                pl.against_wall(i, upper, z0=1.5, sides=_side_of(g), blocks=False, u=_along(g), tries=3)
                break
        pl.against_wall(i, b_fridge(pal), front_clear=0.9, tries=20)
        if not tiny and room.area > 14 and rng.random() < 0.6:
            pl.free_standing(i, b_island(pal, round(float(u(1.2, 1.8)), 2)), margin=0.9)
        elif not tiny:
            pl.free_standing(i, b_dining(pal, 0.55, 0.4), margin=0.6)
        if rng.random() < 0.5:
            pl.against_wall(i, b_plant(pal))
    elif t == "bedroom":
        bw = round(float(_pick(rng, [0.9, 1.4, 1.6, 1.8])), 2)
        for w in sorted({bw, min(bw, 1.4), 0.9}, reverse=True):
            if pl.against_wall(i, b_bed(pal, w), front_clear=0.6, tries=20):
                g = spec.groups[-1]
                for s in (-1, 1):
                    _beside(pl, g, b_drawers(pal, 0.45, 0.5, "nightstand"), s)
                break
        pl.against_wall(i, b_wardrobe(pal, round(float(u(1.0, 1.6)), 2)), front_clear=0.8)
        pl.against_wall(
            i,
            b_drawers(pal, round(float(u(0.8, 1.2)), 2), round(float(u(0.8, 1.1)), 2), "dresser"),
            front_clear=0.6,
        )
        if rng.random() < 0.5:
            pl.against_wall(i, b_clothes_rack(pal), front_clear=0.4)
        if rng.random() < 0.3:
            pl.against_wall(i, b_basket(pal))
        if rng.random() < 0.25:
            pl.against_wall(i, b_gym(pal), front_clear=0.5)
        wall_deco(b_picture(pal, round(float(u(0.5, 1.0)), 2), round(float(u(0.4, 0.7)), 2)), 1.55)
        if rng.random() < 0.5:
            wall_deco(b_mirror(pal, 0.5, 1.1), 1.3)
    elif t == "bathroom":
        pl.against_wall(i, b_toilet(pal), front_clear=0.5, tries=20)
        if pl.against_wall(i, b_vanity(pal, round(float(u(0.6, 1.0)), 2)), front_clear=0.6, tries=20):
            g = spec.groups[-1]
            pl.against_wall(
                i, b_mirror(pal, 0.6, 0.8), z0=1.2, sides=_side_of(g), blocks=False, u=_along(g), tries=2
            )
        if long_side > 2.6 and rng.random() < 0.6:
            pl.against_wall(
                i, b_bathtub(pal, round(float(min(1.7, long_side - 0.9)), 2)), front_clear=0.4, tries=20
            )
        else:
            _corner(pl, i, b_shower(pal))
        wall_deco(b_towel(pal), 1.3)
        if rng.random() < 0.3:
            pl.against_wall(i, b_basket(pal))
    elif t == "office":
        pl.against_wall(i, b_desk(pal, round(float(u(1.2, 1.6)), 2)), front_clear=0.4, tries=20)
        pl.against_wall(
            i, b_shelf(pal, round(float(u(0.8, 1.2)), 2), round(float(u(1.6, 2.0)), 2), 0.17), front_clear=0.6
        )
        wall_deco(b_whiteboard(pal, round(float(u(0.9, 1.5)), 2)), 1.5)
        if rng.random() < 0.5:
            pl.against_wall(i, b_drawers(pal, 0.45, 0.7, "filing_cabinet"), front_clear=0.5)
        if rng.random() < 0.35:
            pl.against_wall(i, b_gym(pal), front_clear=0.5)
        pl.against_wall(i, b_plant(pal))
    elif t == "dining_room":
        pl.free_standing(
            i, b_dining(pal, round(float(u(0.6, 1.0)), 2), round(float(u(0.4, 0.5)), 2)), margin=0.5, tries=20
        )
        pl.against_wall(i, b_upper_cabinet_low(pal, round(float(u(1.2, 1.8)), 2)), front_clear=0.6)
        wall_deco(b_picture(pal, round(float(u(0.7, 1.3)), 2), round(float(u(0.5, 0.8)), 2)), 1.6)
        pl.against_wall(i, b_plant(pal))
    elif t == "hallway":
        if rng.random() < 0.5 and long_side > 3.4:
            _stairs(pl, pal, i)
        pl.against_wall(i, b_console(pal, round(float(u(0.8, 1.2)), 2)))
        pl.against_wall(i, b_bench(pal, round(float(u(0.8, 1.2)), 2)))
        wall_deco(b_mirror(pal, 0.6, 0.9), 1.5)
        wall_deco(b_picture(pal, round(float(u(0.5, 0.9)), 2), round(float(u(0.4, 0.6)), 2)), 1.6)
        if rng.random() < 0.5:
            pl.against_wall(i, b_clothes_rack(pal))
    if not tiny and t not in ("bathroom", "hallway") and rng.random() < 0.3:
        pl.against_wall(i, b_basket(pal))
    if t != "bathroom" and rng.random() < (0.4 if t in ("living_room", "dining_room") else 0.2):
        _beams(pl, pal, i)
    _ceiling_lamp(pl, pal, i)


def b_upper_cabinet_low(pal: _Palette, w: float):
    wood = pal.wood_mat("wood", pal.wood)
    knob = pal.plain("knob", (0.75, 0.65, 0.4), 0.3, 0.9)
    hx, hy = w / 2, 0.23
    p = [_box(0, 0, 0.45, hx, hy, 0.45, wood)]
    p += [_box(s * hx / 2, hy + 0.008, 0.45, hx / 2 - 0.02, 0.006, 0.4, wood) for s in (-1, 1)]
    p += [_box(s * 0.05, hy + 0.02, 0.6, 0.01, 0.01, 0.06, knob) for s in (-1, 1)]
    return _fit([Part("cabinet", "sideboard", p)])


def _along(g: Group) -> float:
    return g.x if abs(math.sin(g.yaw)) < 0.5 else g.y


def _side_of(g: Group) -> str:
    return {0: "S", 2: "N", -1: "W", 1: "E"}[round(g.yaw / (math.pi / 2))]


def _beside(pl: _Placer, g: Group, built, s: int) -> bool:
    hx = built[1]
    return pl.against_wall(g.room, built, sides=_side_of(g), u=_along(g) + s * (g.hx + hx + 0.05), tries=1)


def _corner(pl: _Placer, i: int, built) -> bool:
    x0, y0, x1, y1 = pl.spec.rooms[i].rect
    parts, hx, hy, h = built
    for k in pl.rng.permutation(4):
        cx = x0 + hx + 0.005 if k in (0, 1) else x1 - hx - 0.005
        cy = y0 + hy + 0.005 if k in (0, 2) else y1 - hy - 0.005
        yaw = 0.0 if k in (0, 2) else math.pi
        if pl.try_place(
            Group(
                "shower",
                i,
                round(cx, 4),
                round(cy, 4),
                yaw,
                hx,
                hy,
                h,
                True,
                _mirror_x(parts) if k in (0, 3) else parts,
            )
        ):
            return True
    return False


def _mirror_x(parts: list[Part]) -> list[Part]:
    return [
        Part(
            p.cls,
            p.kind,
            [Prim(q.shape, (-q.center[0], q.center[1], q.center[2]), q.size, q.material) for q in p.prims],
        )
        for p in parts
    ]


def _corner_columns(pl: _Placer, pal: _Palette, i: int) -> None:
    mat = pal.add(
        "column",
        Material(
            (0.92, 0.9, 0.86),
            {"kind": "plaster", "color": (0.92, 0.9, 0.86), "seed": pal.tex_seed()},
            2.0,
            0.9,
            0.1,
        ),
    )
    h = pl.spec.wall_height
    built = _fit([Part("column", "column", [_box(0, 0, h / 2, 0.15, 0.15, h / 2, mat)])])
    for _ in range(2):
        _corner(pl, i, built)


def _beams(pl: _Placer, pal: _Palette, i: int) -> None:
    spec = pl.spec
    x0, y0, x1, y1 = spec.rooms[i].rect
    mat = pal.wood_mat("beamwood", pal.wood, 2.0)
    h = spec.wall_height
    along_x = (x1 - x0) < (y1 - y0)
    n = 2 if max(x1 - x0, y1 - y0) > 3.5 else 1
    for k in range(n):
        f = (k + 1) / (n + 1)
        if along_x:
            cx, cy, hx, hy = (x0 + x1) / 2, y0 + f * (y1 - y0), (x1 - x0) / 2, 0.1
        else:
            cx, cy, hx, hy = x0 + f * (x1 - x0), (y0 + y1) / 2, 0.1, (y1 - y0) / 2
        part = Part("beam", "beam", [_box(0, 0, h - 0.1, hx, hy, 0.1, mat)])
        g = Group("beam", i, round(cx, 4), round(cy, 4), 0.0, hx, hy, h, False, [part], z0=h - 0.2)
        spec.groups.append(g)


def _ceiling_lamp(pl: _Placer, pal: _Palette, i: int) -> None:
    spec = pl.spec
    x0, y0, x1, y1 = spec.rooms[i].rect
    h = spec.wall_height
    cx, cy = round((x0 + x1) / 2, 3), round((y0 + y1) / 2, 3)
    glow = pal.add("lampglow", Material((1.0, 0.97, 0.9), None, None, 0.5, 0.1, 1.0))
    metal = pal.plain("metal", (0.25, 0.25, 0.25), 0.3, 0.8)
    if spec.rooms[i].type in ("dining_room", "kitchen") and pal.rng.random() < 0.6:
        prims = [_cyl(0, 0, h - 0.3, 0.008, 0.3, metal), _cyl(0, 0, h - 0.66, 0.2, 0.06, glow)]
        z0 = h - 0.72
    else:
        prims = [_cyl(0, 0, h - 0.04, 0.22, 0.04, glow)]
        z0 = h - 0.08
    beams = [b for b in spec.groups if b.kind == "beam" and b.room == i]
    if any(
        _overlap2((cx - 0.25, cy - 0.25, cx + 0.25, cy + 0.25), b.aabb()[:2] + b.aabb()[3:5]) for b in beams
    ):
        prims = [_shift(p, 0.0, 0.0, -0.2) for p in prims]
        z0 -= 0.2
    spec.groups.append(
        Group(
            "ceiling_lamp",
            i,
            cx,
            cy,
            0.0,
            0.25,
            0.25,
            h,
            False,
            [Part("lighting", "ceiling_lamp", prims)],
            z0=z0,
        )
    )


def _stairs(pl: _Placer, pal: _Palette, i: int) -> None:
    spec = pl.spec
    x0, y0, x1, y1 = spec.rooms[i].rect
    length = round(min(3.2, max(x1 - x0, y1 - y0) - 1.6), 2)
    parts = b_stairs(pal, length, spec.wall_height - 0.05)[0]
    # the stairs run along the long wall: local y along the wall, so rotate the built frame
    sides = "SN" if (x1 - x0) > (y1 - y0) else "WE"
    rot = [
        Part(
            p.cls,
            p.kind,
            [
                Prim(
                    q.shape,
                    (q.center[1], -q.center[0], q.center[2]),
                    (q.size[1], q.size[0], q.size[2]),
                    q.material,
                )
                for q in p.prims
            ],
        )
        for p in parts
    ]
    pl.against_wall(i, _fit(rot), sides=sides, tries=12)


def _curtains(pl: _Placer, pal: _Palette) -> None:
    spec = pl.spec
    for w in spec.windows:
        room = spec.rooms[w.room]
        if room.type == "bathroom":
            continue
        kind = "blinds" if (room.type in ("kitchen", "office") or pal.rng.random() < 0.3) else "curtain"
        width = w.u1 - w.u0
        if kind == "blinds":
            mat = pal.add("blinds", Material((0.9, 0.88, 0.82), {"kind": "blinds", "seed": 0}, 0.5, 0.7, 0.1))
            drop = round(float(pal.rng.uniform(0.25, 0.6)) * (w.top - w.sill), 3)
            part = Part("blinds", "blinds", [_box(0, 0, drop / 2, width / 2 + 0.04, 0.015, drop / 2, mat)])
            g = _wall_group(spec, w.room, w.side, (w.u0 + w.u1) / 2, _fit([part]), blocks=False, gap=0.04)
            g.z0 = round(w.top + 0.03 - drop, 4)
            g.height = round(w.top + 0.03, 4)
            g.parts = _lift(g.parts, g.z0)
            spec.groups.append(g)
        else:
            mat = pal.fabric_mat("curtain", pal.fabric2 if pal.rng.random() < 0.5 else pal.accent)
            ch = round(w.top + 0.15, 3)
            for s in (-1, 1):
                part = Part("curtain", "curtain", [_box(0, 0, ch / 2, 0.16, 0.03, ch / 2, mat)])
                u = (w.u0 + w.u1) / 2 + s * (width / 2 + 0.18)
                pl.against_wall(w.room, _fit([part]), sides=w.side, u=u, tries=1)


def _window_frames(spec: HouseSpec, pal: _Palette) -> None:
    """Frame, sill and mullion of every window, set into the wall opening (class window)."""
    frame = pal.plain("wframe", pal.trim if pal.rng.random() < 0.6 else pal.wood, 0.4)
    for w in spec.windows:
        hw, hh, zc = (w.u1 - w.u0) / 2, (w.top - w.sill) / 2, (w.top + w.sill) / 2
        p = [
            _box(0, 0.0, w.sill - 0.015, hw + 0.06, 0.07, 0.015, frame),
            _box(-hw + 0.025, -0.05, zc, 0.025, 0.03, hh, frame), _box(hw - 0.025, -0.05, zc, 0.025, 0.03, hh, frame),
            _box(0, -0.05, w.top - 0.025, hw, 0.03, 0.025, frame), _box(0, -0.05, w.sill + 0.025, hw, 0.03, 0.025, frame),
        ]  # fmt: skip
        if hw > 0.55:
            p.append(_box(0, -0.05, zc, 0.02, 0.025, hh, frame))
        g = _wall_group(
            spec,
            w.room,
            w.side,
            (w.u0 + w.u1) / 2,
            ([Part("window", "window_frame", p)], hw + 0.06, 0.0, w.top),
            blocks=False,
        )
        g.z0 = round(w.sill - 0.03, 4)
        spec.groups.append(g)


def _front_door(pl: _Placer, pal: _Palette) -> None:
    """A closed entrance door set into an exterior wall of the hallway or living room."""
    spec = pl.spec
    for i, r in enumerate(spec.rooms):
        if r.type not in ("hallway", "living_room"):
            continue
        cx0, cy0, cx1, cy1 = r.cell
        for side, on in (
            ("S", cy0 == 0),
            ("N", cy1 == spec.depth),
            ("W", cx0 == 0),
            ("E", cx1 == spec.width),
        ):
            lo, hi = _side_span(r.rect, side)
            if not on or hi - lo < 1.6:
                continue
            leaf = pal.add(
                "doorleaf",
                Material(
                    pal.door, {"kind": "wood", "color": pal.door, "seed": 7, "planks": 1}, 1.0, 0.5, 0.3
                ),
            )
            knob = pal.plain("knob", (0.75, 0.65, 0.4), 0.3, 0.9)
            p = [
                _box(0, 0.02, DOOR_HEIGHT / 2, 0.47, 0.02, DOOR_HEIGHT / 2, leaf),
                _box(0.36, 0.05, 1.0, 0.02, 0.03, 0.02, knob),
            ]
            p += _casing(pal, 0.47, 0.045)
            built = _fit([Part("door", "front_door", p)])
            if pl.against_wall(i, built, sides=side, blocks=False, tries=6):
                return


def _casing(pal: _Palette, half_w: float, y: float) -> list[Prim]:
    trim = pal.plain("trim", pal.trim, 0.5)
    return [
        _box(-half_w - 0.04, y - 0.035, DOOR_HEIGHT / 2, 0.04, 0.012, DOOR_HEIGHT / 2 + 0.02, trim),
        _box(half_w + 0.04, y - 0.035, DOOR_HEIGHT / 2, 0.04, 0.012, DOOR_HEIGHT / 2 + 0.02, trim),
        _box(0, y - 0.035, DOOR_HEIGHT + 0.04, half_w + 0.08, 0.012, 0.04, trim),
    ]


def _door_leaves(pl: _Placer, pal: _Palette) -> None:
    """Door casings on both faces of every opening, and an open leaf against the wall where it fits."""
    spec = pl.spec
    leaf = pal.add(
        "doorleaf",
        Material(pal.door, {"kind": "wood", "color": pal.door, "seed": 7, "planks": 1}, 1.0, 0.5, 0.3),
    )
    for d in spec.doors:
        x0, y0, x1, y1 = d.rect
        w = d.width
        for room, sign in ((d.a, 1), (d.b, -1)):
            rr = spec.rooms[room].rect
            if d.axis == "x":
                side = "N" if abs(rr[3] - y0) < 1e-6 else "S"
                uc = (x0 + x1) / 2
            else:
                side = "E" if abs(rr[2] - x0) < 1e-6 else "W"
                uc = (y0 + y1) / 2
            casing = _fit([Part("door", "door_frame", _casing(pal, w / 2, 0.05))])
            g = _wall_group(spec, room, side, uc, casing, blocks=False)
            spec.groups.append(g)
            if sign != 1:
                continue
            prims = [_box(0, 0, DOOR_HEIGHT / 2 - 0.01, w / 2 - 0.02, 0.02, DOOR_HEIGHT / 2 - 0.01, leaf)]
            built = _fit([Part("door", "door_leaf", prims)])
            for s in pl.rng.permutation([-1, 1]):
                g = _wall_group(
                    spec, room, side, uc + s * (w / 2 + 0.1 + w / 2), built, blocks=True, gap=0.03
                )
                lo, hi = _side_span(rr, side)
                if lo + 0.05 < _along(g) - g.hx and _along(g) + g.hx < hi - 0.05 and pl.try_place(g):
                    break


def _wall_group(
    spec: HouseSpec, room: int, side: str, u: float, built, blocks: bool, gap: float = 0.0
) -> Group:
    parts, hx, hy, height = built
    x0, y0, x1, y1 = spec.rooms[room].rect
    off = hy + gap
    x, y, yaw = {
        "S": (u, y0 + off, 0.0),
        "N": (u, y1 - off, math.pi),
        "W": (x0 + off, u, -math.pi / 2),
        "E": (x1 - off, u, math.pi / 2),
    }[side]
    return Group(parts[0].kind, room, round(x, 4), round(y, 4), yaw, hx, hy, height, blocks, parts)


# ------------------------------------------------------------------------------------------------


def generate_house(seed: int, size: str = "full") -> HouseSpec:
    """A seeded house; the same seed and size give the same spec on every machine."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng([int(seed), SIZES.index(size)])
    t = 0.1
    for _ in range(50):
        if size == "tiny":
            n = int(rng.integers(2, 4))
            area = float(rng.uniform(18, 28))
            min_dim = 2.4
        else:
            n = int(rng.integers(4, 11))
            area = float(np.clip(n * rng.uniform(14, 22), 62, 196))
            min_dim = 2.3
        aspect = float(rng.uniform(1.0, 1.6))
        w = round(math.sqrt(area * aspect), 1)
        d = round(area / w, 1)
        cells = _split_cells(rng, w, d, n, min_dim)
        if len(cells) != n:
            continue
        types = _assign_types(rng, cells, size)
        doors = _plan_doors(rng, cells, types, t)
        if doors is not None:
            break
    else:  # pragma: no cover - the layout loop always succeeds in practice
        raise RuntimeError(f"could not lay out house {seed}")
    pal = _Palette(rng)
    ceiling = pal.add(
        "ceiling",
        Material(
            (0.96, 0.96, 0.95),
            {"kind": "plaster", "color": (0.96, 0.96, 0.95), "seed": pal.tex_seed()},
            2.0,
            0.95,
            0.05,
        ),
    )
    rooms = []
    for c, ty in zip(cells, types, strict=True):
        rect = (
            round(c[0] + t / 2, 3),
            round(c[1] + t / 2, 3),
            round(c[2] - t / 2, 3),
            round(c[3] - t / 2, 3),
        )
        rooms.append(Room(ty, c, rect, pal.floor_mat(ty), pal.wall_mat(ty), ceiling))
    windows = _plan_windows(rng, rooms, w, d, t)
    warm = float(rng.uniform(0.0, 1.0))
    light_col = (1.0, round(0.9 + 0.08 * (1 - warm), 3), round(0.75 + 0.2 * (1 - warm), 3))
    bright = float(rng.uniform(0.8, 1.2))
    lights = []
    height = round(float(rng.uniform(2.5, 2.8)), 2)
    for r in rooms:
        x0, y0, x1, y1 = r.rect
        k = round(bright * (0.7 + 0.1 * r.area), 3)
        lights.append(
            Light(
                (round((x0 + x1) / 2, 3), round((y0 + y1) / 2, 3), round(height - 1.0, 3)),
                tuple(round(k * c, 3) for c in light_col),
            )
        )
    amb = round(float(rng.uniform(0.38, 0.5)), 3)
    spec = HouseSpec(
        seed, size, w, d, height, t, rooms, doors, windows, [], lights, (amb, amb, round(amb * 1.02, 3)), {}
    )
    pal.add("sky", Material((0.6, 0.75, 0.9), {"kind": "sky", "seed": pal.tex_seed()}, None, 1.0, 0.0, 0.9))
    pal.add(
        "ground", Material((0.3, 0.45, 0.2), {"kind": "grass", "seed": pal.tex_seed()}, 2.0, 1.0, 0.0, 0.5)
    )
    pal.add(
        "far", Material((0.6, 0.7, 0.6), {"kind": "landscape", "seed": pal.tex_seed()}, None, 1.0, 0.0, 0.8)
    )
    spec.outside = {"sky": "sky", "ground": "ground", "far": "far"}
    pl = _Placer(spec, rng)
    _window_frames(spec, pal)
    _door_leaves(pl, pal)
    _front_door(pl, pal)
    _curtains(pl, pal)
    for i in range(len(rooms)):
        _furnish(pl, pal, i, size == "tiny")
    spec.materials = pal.materials
    return HouseSpec.from_json(spec.to_json())  # canonical form: exactly what a JSON round trip gives
