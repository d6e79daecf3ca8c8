"""HouseSpec -> SAPIEN scene; first-person RGB, mpcat40 class map and z-depth. The only SAPIEN module.

One ``Renderer`` per process (``get_renderer()``) keeps the Vulkan context (and the shader JIT of
the first frame) alive across houses; each loaded house is its own scene, so any number of them
render side by side (a scene is freed when its last reference goes, or by ``close()``). Floors, walls,
ceilings and furniture boxes are triangle meshes with their own UVs (textures tile in metres);
cylinders and spheres are SAPIEN primitives (one colour). The outside, seen through the windows,
is a large textured box (sky, landscape, grass) labelled ``window``.
"""

from __future__ import annotations

import logging
import math
import sys
from dataclasses import dataclass
from typing import TextIO

import numpy as np
import sapien

from evl_bench.taxonomy import CLASS_ID, UNKNOWN
from evl_bench.world.geometry import CameraConfig, Pose2D
from evl_bench.world.house import HouseSpec, Material, Prim
from evl_bench.world.textures import texture_file

_log = logging.getLogger(__name__)
FIRST_FRAME_NOTE = (
    "evl-bench: first frame of this process: SAPIEN builds its shaders and lookup tables "
    "(about 20 s on lavapipe; later frames take milliseconds)"
)

OUTSIDE_MARGIN_M = 14.0
WINDOW_REVEAL_M = 0.15


@dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    labels: np.ndarray  # (H, W) uint8 class ids 0..39 (UNKNOWN where nothing was hit)
    depth: np.ndarray  # (H, W) float32 z-depth in metres
    K: np.ndarray  # (3, 3) float64
    cam_to_world: np.ndarray  # (4, 4) float64, OpenCV convention
    pose: Pose2D


# ------------------------------------------------------------------------------------------------
# Mesh building (pure numpy)
# ------------------------------------------------------------------------------------------------


class MeshBuilder:
    """Accumulates textured quads; ``tile`` metres per texture repeat, or None to stretch 0..1."""

    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.n: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.count = 0

    def quad(self, p, a, b, tile: float | None, uv0=(0.0, 0.0)) -> None:
        """Quad p, p+a, p+a+b, p+b facing a x b; uv0 offsets a tiled texture (metres)."""
        p, a, b = (np.asarray(x, dtype=np.float64) for x in (p, a, b))
        la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        if la < 1e-9 or lb < 1e-9:
            return
        nrm = np.cross(a, b)
        nrm /= np.linalg.norm(nrm)
        self.v.append(np.stack([p, p + a, p + a + b, p + b]))
        self.n.append(np.repeat(nrm[None], 4, 0))
        if tile is None:
            su, sv, ou, ov = 1.0, 1.0, 0.0, 0.0
        else:
            su, sv, ou, ov = la / tile, lb / tile, uv0[0] / tile, uv0[1] / tile
        self.uv.append(
            np.array([[ou, -ov], [ou + su, -ov], [ou + su, -ov - sv], [ou, -ov - sv]]) + [0.0, 1.0]
        )
        self.count += 1

    def box(self, center, half, tile: float | None) -> None:
        c, h = np.asarray(center, dtype=np.float64), np.asarray(half, dtype=np.float64)
        ex, ey, ez = np.eye(3) * (2 * h)[:, None]
        faces = [
            ((0, 0, 1), ex, ey),
            ((0, 0, -1), ey, ex),
            ((1, 0, 0), ey, ez),
            ((-1, 0, 0), -ey, ez),
            ((0, 1, 0), -ex, ez),
            ((0, -1, 0), ex, ez),
        ]
        for n, a, b in faces:
            p = c + np.asarray(n) * h - a / 2 - b / 2
            self.quad(p, a, b, tile)

    def arrays(self):
        v = np.concatenate(self.v).astype(np.float32)
        tris = (np.arange(self.count)[:, None, None] * 4 + np.array([[0, 1, 2], [0, 2, 3]])[None]).reshape(
            -1, 3
        )
        return (
            v,
            tris.astype(np.uint32),
            np.concatenate(self.n).astype(np.float32),
            np.concatenate(self.uv).astype(np.float32),
        )


def wall_pieces(
    length: float, height: float, holes: list[tuple[float, float, float, float]]
) -> list[tuple[float, float, float, float]]:
    """Rectangles (u0, u1, z0, z1) covering [0, length] x [0, height] minus holes (u0, u1, z0, z1)."""
    cuts = sorted({0.0, length, *(min(max(x, 0.0), length) for h in holes for x in h[:2])})
    out = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if b - a < 1e-9:
            continue
        zs = sorted((h[2], h[3]) for h in holes if h[0] <= a + 1e-9 and h[1] >= b - 1e-9)
        z = 0.0
        for z0, z1 in zs:
            if z0 > z:
                out.append((a, b, z, z0))
            z = max(z, z1)
        if z < height:
            out.append((a, b, z, height))
    return out


def _side_frame(rect, side: str):
    """(origin, unit direction along the wall, inward normal, along-axis index) of a room side."""
    x0, y0, x1, y1 = rect
    return {
        "S": ((x1, y0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0),
        "N": ((x0, y1, 0.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), 0),
        "W": ((x0, y0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), 1),
        "E": ((x1, y1, 0.0), (0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), 1),
    }[side]


def _to_u(origin, d, axis: int, w: float) -> float:
    return (w - origin[axis]) * d[axis]


def room_structure(spec: HouseSpec, i: int) -> dict[str, MeshBuilder]:
    """Meshes of one room: 'floor', 'ceiling', 'wall' (with door / window holes and their reveals)."""
    room = spec.rooms[i]
    x0, y0, x1, y1 = room.rect
    H = spec.wall_height
    mats = spec.materials
    floor, ceil, wall = MeshBuilder(), MeshBuilder(), MeshBuilder()
    floor.quad((x0, y0, 0), (x1 - x0, 0, 0), (0, y1 - y0, 0), mats[room.floor].tile_m, (x0, y0))
    ceil.quad((x0, y0, H), (0, y1 - y0, 0), (x1 - x0, 0, 0), mats[room.ceiling].tile_m, (y0, x0))
    wt = mats[room.wall].tile_m
    for side in "SNWE":
        o, d, n, ax = _side_frame(room.rect, side)
        length = (x1 - x0) if ax == 0 else (y1 - y0)
        holes = []
        for door in spec.doors:
            if i in (door.a, door.b) and _door_side(spec, door, i) == side:
                r = door.rect
                lo, hi = (r[0], r[2]) if ax == 0 else (r[1], r[3])
                u0, u1 = sorted((_to_u(o, d, ax, lo), _to_u(o, d, ax, hi)))
                holes.append((u0, u1, 0.0, door.height))
        for w in spec.windows:
            if w.room == i and w.side == side:
                u0, u1 = sorted((_to_u(o, d, ax, w.u0), _to_u(o, d, ax, w.u1)))
                holes.append((u0, u1, w.sill, w.top))
                _window_reveal(wall, o, d, n, u0, u1, w.sill, w.top, wt)
        for u0, u1, z0, z1 in wall_pieces(length, H, holes):
            p = np.add(o, np.multiply(d, u0)) + (0, 0, z0)
            wall.quad(p, np.multiply(d, u1 - u0), (0, 0, z1 - z0), wt, (u0, z0))
    for door in spec.doors:
        if door.a == i:  # reveals of each opening once
            _door_reveal(wall, door, wt)
        if i in (door.a, door.b):
            dx0, dy0, dx1, dy1 = door.rect
            if door.a == i:
                floor.quad(
                    (dx0, dy0, 0), (dx1 - dx0, 0, 0), (0, dy1 - dy0, 0), mats[room.floor].tile_m, (dx0, dy0)
                )
    return {"floor": floor, "ceiling": ceil, "wall": wall}


def _door_side(spec: HouseSpec, door, i: int) -> str:
    rr = spec.rooms[i].rect
    if door.axis == "x":
        return "N" if abs(rr[3] - door.rect[1]) < 1e-6 else "S"
    return "E" if abs(rr[2] - door.rect[0]) < 1e-6 else "W"


def _door_reveal(mb: MeshBuilder, door, tile) -> None:
    x0, y0, x1, y1 = door.rect
    h = door.height
    if door.axis == "x":  # wall along x: jambs at x0 (facing +x) and x1 (facing -x)
        mb.quad((x0, y1, 0), (0, y0 - y1, 0), (0, 0, h), tile)
        mb.quad((x1, y0, 0), (0, y1 - y0, 0), (0, 0, h), tile)
    else:
        mb.quad((x0, y0, 0), (x1 - x0, 0, 0), (0, 0, h), tile)
        mb.quad((x1, y1, 0), (x0 - x1, 0, 0), (0, 0, h), tile)
    mb.quad((x0, y0, h), (0, y1 - y0, 0), (x1 - x0, 0, 0), tile)


def _window_reveal(mb: MeshBuilder, o, d, n, u0, u1, sill, top, tile) -> None:
    o, d, n = (np.asarray(v, dtype=np.float64) for v in (o, d, n))
    out = -n * WINDOW_REVEAL_M
    a, b = o + d * u0, o + d * u1
    up = np.array([0.0, 0.0, 1.0])
    mb.quad(b + up * sill, -d * (u1 - u0), out, tile)  # sill, facing up
    mb.quad(a + up * top, d * (u1 - u0), out, tile)  # head, facing down
    mb.quad(a + up * sill, out, up * (top - sill), tile)  # side at u0, facing +d
    mb.quad(b + out + up * sill, -out, up * (top - sill), tile)  # side at u1, facing -d


def outside_meshes(spec: HouseSpec) -> dict[str, MeshBuilder]:
    """Ground, sky and a panorama on four far walls, all facing the house."""
    m = OUTSIDE_MARGIN_M
    x0, y0, x1, y1 = -m, -m, spec.width + m, spec.depth + m
    zb, zt = -2.0, 6.0
    ground, sky, far = MeshBuilder(), MeshBuilder(), MeshBuilder()
    gt = spec.materials[spec.outside["ground"]].tile_m
    ground.quad((x0, y0, -0.02), (x1 - x0, 0, 0), (0, y1 - y0, 0), gt)
    sky.quad((x0, y0, zt), (0, y1 - y0, 0), (x1 - x0, 0, 0), None)
    for side in "SNWE":
        o, d, _, ax = _side_frame((x0, y0, x1, y1), side)
        length = (x1 - x0) if ax == 0 else (y1 - y0)
        far.quad(np.add(o, (0, 0, zb)), np.multiply(d, length), (0, 0, zt - zb), None)
    return {"ground": ground, "sky": sky, "far": far}


def prim_meshes(prims: list[Prim], materials: dict[str, Material]) -> dict[str, MeshBuilder]:
    """Box prims grouped by material as meshes (cylinders and spheres are left to SAPIEN)."""
    out: dict[str, MeshBuilder] = {}
    for q in prims:
        if q.shape == "box":
            out.setdefault(q.material, MeshBuilder()).box(q.center, q.size, materials[q.material].tile_m)
    return out


# ------------------------------------------------------------------------------------------------
# SAPIEN
# ------------------------------------------------------------------------------------------------


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


_UPRIGHT = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]  # SAPIEN cylinders lie along +x


class Renderer:
    """Holds the SAPIEN renderer (Vulkan context) and the texture cache for the process."""

    def __init__(self) -> None:
        sapien.render.set_global_config(max_num_materials=4096, max_num_textures=2048)
        self._renderer = sapien.render.SapienRenderer()
        self._textures: dict[str, sapien.render.RenderTexture2D] = {}
        self.rendered_a_frame = False

    def texture(self, spec: dict) -> sapien.render.RenderTexture2D:
        path = str(texture_file(spec))
        if path not in self._textures:
            self._textures[path] = sapien.render.RenderTexture2D(path, mipmap_levels=4, srgb=True)
        return self._textures[path]

    def load(self, spec: HouseSpec, camera: CameraConfig | None = None) -> HouseScene:
        """Build the house's scene (a new one: scenes loaded before stay usable)."""
        return HouseScene(self, spec, camera or CameraConfig())

    def bare_scene(self, camera: CameraConfig | None = None) -> HouseScene:
        """A scene with one lit box in front of the camera (for measuring the fixed per-frame cost)."""
        return HouseScene(self, None, camera or CameraConfig())


_RENDERER: Renderer | None = None


def announce_first_frame(stream: TextIO | None = None) -> None:
    """Say once, before the process's first frame, why it takes long: an INFO log record, and the same line
    on stderr when it is a terminal and logging is not configured (a script or a shell; not pytest)."""
    stream = sys.stderr if stream is None else stream
    if not _log.hasHandlers() and getattr(stream, "isatty", lambda: False)():
        print(FIRST_FRAME_NOTE, file=stream, flush=True)
    else:
        _log.info(FIRST_FRAME_NOTE)


def get_renderer() -> Renderer:
    """The process-wide renderer (created on first use)."""
    global _RENDERER
    if _RENDERER is None:
        _RENDERER = Renderer()
    return _RENDERER


class HouseScene:
    """A loaded house with one first-person camera."""

    def __init__(self, renderer: Renderer, spec: HouseSpec | None, camera: CameraConfig):
        self.spec, self.camera_config = spec, camera
        self._r = renderer
        self.scene = sapien.Scene([sapien.render.RenderSystem()])
        self._materials: dict[str, sapien.render.RenderMaterial] = {}
        self._classes: dict[int, int] = {}
        if spec is None:
            self._build_bare()
        else:
            self._build(spec)
        ids = max(self._classes) + 1 if self._classes else 1
        self._lut = np.full(max(ids, 1) + 64, UNKNOWN, dtype=np.uint8)
        for k, c in self._classes.items():
            self._lut[k] = c
        cfg = camera
        self._cam = self.scene.add_camera(
            "fpv", cfg.width, cfg.height, math.radians(cfg.fovy_deg), cfg.near, cfg.far
        )

    # -- building --------------------------------------------------------------------------------
    def _material(self, name: str, mat: Material | None = None) -> sapien.render.RenderMaterial:
        if name not in self._materials:
            if mat is None:
                if self.spec is None:
                    raise KeyError(f"material {name!r}: this scene has no house spec to look it up in")
                mat = self.spec.materials[name]
            m = mat
            rm = sapien.render.RenderMaterial(
                base_color=[*m.color, 1.0], roughness=m.roughness, specular=m.specular
            )
            if m.texture is not None:
                tex = self._r.texture(m.texture)
                rm.base_color_texture = tex
                if m.emission > 0:
                    rm.emission_texture = tex
            if m.emission > 0:
                rm.emission = (
                    [m.emission, m.emission, m.emission, 1.0]
                    if m.texture
                    else [*(c * m.emission for c in m.color), 1.0]
                )
            self._materials[name] = rm
        return self._materials[name]

    def _entity(self, cls: str, shapes, pose: sapien.Pose) -> None:
        comp = sapien.render.RenderBodyComponent()
        for s in shapes:
            comp.attach(s)
        ent = sapien.Entity()
        ent.add_component(comp)
        ent.set_pose(pose)
        self.scene.add_entity(ent)
        self._classes[ent.per_scene_id] = CLASS_ID[cls]

    def _mesh_shapes(self, meshes: dict[str, MeshBuilder], mat_of) -> list:
        out = []
        for key, mb in meshes.items():
            if mb.count:
                v, t, n, uv = mb.arrays()
                out.append(sapien.render.RenderShapeTriangleMesh(v, t, n, uv, self._material(mat_of(key))))
        return out

    def _build(self, spec: HouseSpec) -> None:
        origin = sapien.Pose()
        for i, room in enumerate(spec.rooms):
            meshes = room_structure(spec, i)
            names = {"floor": room.floor, "ceiling": room.ceiling, "wall": room.wall}
            for key, mb in meshes.items():
                self._entity(key, self._mesh_shapes({key: mb}, names.__getitem__), origin)
        out = outside_meshes(spec)
        self._entity("window", self._mesh_shapes(out, spec.outside.__getitem__), origin)
        for g in spec.groups:
            pose = sapien.Pose([g.x, g.y, 0.0], _yaw_quat(g.yaw))
            for part in g.parts:
                shapes = self._mesh_shapes(prim_meshes(part.prims, spec.materials), lambda k: k)
                for q in part.prims:
                    if q.shape == "cylinder":
                        s = sapien.render.RenderShapeCylinder(
                            q.size[0], q.size[2], self._material(q.material)
                        )
                        s.local_pose = sapien.Pose(list(q.center), _UPRIGHT)
                    elif q.shape == "sphere":
                        s = sapien.render.RenderShapeSphere(q.size[0], self._material(q.material))
                        s.local_pose = sapien.Pose(list(q.center))
                    else:
                        continue
                    shapes.append(s)
                self._entity(part.cls, shapes, pose)
        self.scene.set_ambient_light(list(spec.ambient))
        for li in spec.lights:
            self.scene.add_point_light(list(li.position), list(li.color), shadow=False)

    def _build_bare(self) -> None:
        mb = MeshBuilder()
        mb.box((2.0, 0.0, 1.25), (0.5, 0.5, 0.5), None)
        mat = Material((0.8, 0.3, 0.3))
        self._entity(
            "misc",
            [sapien.render.RenderShapeTriangleMesh(*mb.arrays(), self._material("box", mat))],
            sapien.Pose(),
        )
        self.scene.set_ambient_light([0.3, 0.3, 0.3])
        self.scene.add_point_light([0.0, 0.0, 2.5], [2.0, 2.0, 2.0], shadow=False)

    # -- rendering -------------------------------------------------------------------------------
    def render(self, pose: Pose2D) -> Frame:
        """RGB, class ids and z-depth from the first-person camera at ``pose``."""
        if self.scene is None:
            raise RuntimeError("this HouseScene was closed")
        cfg = self.camera_config
        self._cam.entity.set_pose(sapien.Pose([pose.x, pose.y, cfg.height_m], _yaw_quat(pose.yaw)))
        self.scene.update_render()
        if not self._r.rendered_a_frame:
            announce_first_frame()
            self._r.rendered_a_frame = True
        self._cam.take_picture()
        rgba = self._cam.get_picture("Color")
        seg = self._cam.get_picture("Segmentation")
        pos = self._cam.get_picture("Position")
        rgb = (np.clip(rgba[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        ids = seg[..., 1].astype(np.int64)
        labels = self._lut[np.minimum(ids, len(self._lut) - 1)]
        depth = np.ascontiguousarray(-pos[..., 2], dtype=np.float32)
        return Frame(rgb, labels, depth, cfg.intrinsics(), cfg.cam_to_world(pose), pose)

    def close(self) -> None:
        """Free the SAPIEN scene."""
        self._cam = None
        self._materials = {}
        self.scene = None


def device_summary() -> str:
    """SAPIEN's description of the available render devices."""
    return str(sapien.render.get_device_summary())


def check_render_device() -> None:
    """Raise RuntimeError if SAPIEN finds no usable render device."""
    sapien.Scene([sapien.render.RenderSystem()])
