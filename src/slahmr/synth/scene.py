"""A static textured scene and a z-buffered CPU renderer (colour + depth).

World: z up, metres, the floor is the plane z = 0. The scene is a set of textured rectangles
(:class:`Quad`): a floor, four walls and a few boxes that give parallax. Textures are collages of
scikit-image's bundled photographs over multi-scale colour noise, so SIFT finds many distinct
features at every scale; ``texture="low"`` gives smooth, low-contrast blotches instead (a
texture-poor scene for failure tests). Everything is generated from a seed.

Rendering (:func:`render`) casts one ray per pixel centre and intersects it with every rectangle
analytically (ray-plane, inside test, z-buffer), then samples the winning rectangle's texture with
``cv2.remap`` on a mip-map pyramid, the level chosen per pixel from the analytic texel footprint
(trilinear). It returns the image and the z-depth so that other objects (people) can be composited
later by a depth test. Cameras are world-to-camera ``x_c = R x_w + t`` in OpenCV axes (x right,
y down, z forward) with intrinsics ``[fx, fy, cx, cy]``. Pixel coordinates are continuous with the
top-left corner of the image at (0, 0), so pixel ``(row i, column j)`` has its centre at
``(j + 0.5, i + 0.5)`` and ``cx = W / 2`` is the image centre (COLMAP's and SLAHMR's convention).

A rectangle is seen from the side where ``u`` points right and ``v`` points down on the screen
(texture x along ``u``, texture rows along ``v``), i.e. its outward normal is ``v × u``; the other
side is culled unless ``two_sided``.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import skimage.data
from PIL import Image

log = logging.getLogger(__name__)

NEAR = 0.01  # near plane, metres
_REMAP_COLS = 4096
SKY_RGB = (172, 196, 224)

# Colour and grey photographs bundled with scikit-image (read from its package folder; never fetched).
PHOTOS = (
    "astronaut.png",
    "chelsea.png",
    "coffee.png",
    "rocket.jpg",
    "motorcycle_left.png",
    "hubble_deep_field.jpg",
    "retina.jpg",
    "camera.png",
    "brick.png",
    "grass.png",
    "gravel.png",
    "coins.png",
    "moon.png",
    "page.png",
    "text.png",
)


# --------------------------------------------------------------------------------------------
# Textures
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Texture:
    """A mip-map pyramid of an RGB uint8 image; ``levels[0]`` is full resolution."""

    levels: tuple[np.ndarray, ...]

    @classmethod
    def from_image(cls, image: np.ndarray) -> Texture:
        """Build the pyramid (Gaussian ``pyrDown``) down to a few pixels. ``image`` (H,W,3) uint8 RGB."""
        image = np.ascontiguousarray(image, dtype=np.uint8)
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"texture must be (H, W, 3) uint8, got {image.shape}")
        levels = [image]
        while min(levels[-1].shape[:2]) >= 8:
            levels.append(cv2.pyrDown(levels[-1]))
        return cls(tuple(levels))

    @property
    def width(self) -> int:
        return self.levels[0].shape[1]

    @property
    def height(self) -> int:
        return self.levels[0].shape[0]


@functools.cache
def _photos() -> tuple[np.ndarray, ...]:
    """The bundled scikit-image photographs as RGB uint8 arrays (grey ones replicated)."""
    root = Path(skimage.data.__file__).parent
    out = []
    for name in PHOTOS:
        p = root / name
        if not p.is_file():  # a trimmed scikit-image install: use what is there
            log.debug("photo %s not in %s", name, root)
            continue
        with Image.open(p) as im:
            out.append(np.asarray(im.convert("RGB")))
    if not out:
        raise RuntimeError(f"none of the scikit-image photographs {PHOTOS} found in {root}")
    return tuple(out)


def _noise(rng: np.random.Generator, h: int, w: int, cells: Sequence[int], std: float) -> np.ndarray:
    """Multi-scale colour noise (h,w,3) float32, zero mean, about ``std`` per channel.

    Each octave is a grid of Gaussian values with the given cell size in pixels, upsampled bicubically;
    the amplitude grows slowly with the cell size (mild 1/f spectrum) and the octave colours are mixed.
    """
    acc = np.zeros((h, w, 3), np.float32)
    for c in cells:
        gh, gw = max(2, int(np.ceil(h / c)) + 1), max(2, int(np.ceil(w / c)) + 1)
        g = rng.standard_normal((gh, gw, 3)).astype(np.float32)
        g = g @ (rng.standard_normal((3, 3)).astype(np.float32) * 0.5 + np.eye(3, dtype=np.float32))
        up = cv2.resize(g, (gw * c, gh * c), interpolation=cv2.INTER_CUBIC)[:h, :w]
        acc += up * float(c) ** 0.3
    acc -= acc.mean(axis=(0, 1))
    return acc * (std / max(float(acc.std()), 1e-6))


def _paste_photo(canvas: np.ndarray, photo: np.ndarray, rng: np.random.Generator, size_px: float) -> None:
    """Alpha-blend a random crop of ``photo`` (rotated, scaled to ``size_px``, tinted) onto ``canvas``."""
    ph, pw = photo.shape[:2]
    fw, fh = rng.uniform(0.3, 1.0, size=2)
    cw, ch = max(8, int(pw * fw)), max(8, int(ph * fh))
    x0, y0 = rng.integers(0, pw - cw + 1), rng.integers(0, ph - ch + 1)
    crop = photo[y0 : y0 + ch, x0 : x0 + cw].astype(np.float32)
    crop = crop * rng.uniform(0.7, 1.3, size=3).astype(np.float32) + rng.uniform(-30, 30)
    scale = size_px / max(cw, ch)
    ang = rng.uniform(0, 360)
    M = cv2.getRotationMatrix2D((cw / 2, ch / 2), ang, scale)
    corners = np.array([[0, 0, 1], [cw, 0, 1], [0, ch, 1], [cw, ch, 1]], np.float64) @ M.T
    lo, hi = corners.min(0), corners.max(0)
    ow, oh = int(np.ceil(hi[0] - lo[0])), int(np.ceil(hi[1] - lo[1]))
    if ow < 2 or oh < 2:
        return
    M[:, 2] -= lo
    warped = cv2.warpAffine(crop, M, (ow, oh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    alpha = cv2.warpAffine(np.ones((ch, cw), np.float32), M, (ow, oh), flags=cv2.INTER_LINEAR)
    alpha *= rng.uniform(0.75, 1.0)
    H, W = canvas.shape[:2]
    px, py = int(rng.integers(-ow // 2, W - ow // 2)), int(rng.integers(-oh // 2, H - oh // 2))
    xa, ya, xb, yb = max(px, 0), max(py, 0), min(px + ow, W), min(py + oh, H)
    if xb <= xa or yb <= ya:
        return
    sub = (slice(ya - py, yb - py), slice(xa - px, xb - px))
    a = alpha[sub][..., None]
    region = canvas[ya:yb, xa:xb]
    region *= 1.0 - a
    region += a * warped[sub]


def texture_image(
    rng: np.random.Generator, width: int, height: int, kind: str = "rich", photo_px: tuple[float, float] = (60, 250), photos_per_mpx: float = 40.0
) -> np.ndarray:
    """A seeded texture image (height, width, 3) uint8 RGB.

    ``kind="rich"``: multi-scale colour noise (cells 3..384 px) under a collage of photo crops
    (``photos_per_mpx`` per million pixels, each ``photo_px`` pixels across). ``kind="low"``: only
    coarse, low-contrast blotches (cells ≥ 96 px, std 5 grey levels), no photos.
    """
    if kind == "rich":
        base = rng.uniform(70, 170, size=3).astype(np.float32)
        img = base + _noise(rng, height, width, (3, 6, 12, 24, 48, 96, 192, 384), std=38.0)
        photos = _photos()
        n = int(round(photos_per_mpx * width * height / 1e6))
        for _ in range(n):
            _paste_photo(img, photos[rng.integers(len(photos))], rng, rng.uniform(*photo_px))
    elif kind == "low":
        base = rng.uniform(110, 150, size=3).astype(np.float32)
        img = base + _noise(rng, height, width, (96, 192, 384), std=5.0)
    else:
        raise ValueError(f"texture kind {kind!r}: expected 'rich' or 'low'")
    return np.clip(img, 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# Geometry of the scene
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Quad:
    """A textured rectangle ``origin + a u + b v`` for ``a, b`` in [0, 1] (``u ⟂ v``), metres.

    Texture column ``a * width``, row ``b * height``. Seen from the side of the normal ``v × u``.
    ``shade`` multiplies the colour (cheap flat lighting).
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    texture: Texture
    name: str = ""
    shade: float = 1.0
    two_sided: bool = False

    def __post_init__(self):
        for k in ("origin", "u", "v"):
            object.__setattr__(self, k, np.asarray(getattr(self, k), dtype=np.float64).reshape(3))
        uu, vv = float(self.u @ self.u), float(self.v @ self.v)
        if uu <= 0 or vv <= 0 or abs(float(self.u @ self.v)) > 1e-9 * np.sqrt(uu * vv):
            raise ValueError(f"quad {self.name!r}: u and v must be non-zero and perpendicular")

    @property
    def normal(self) -> np.ndarray:
        """Unit outward normal ``v × u / |v × u|`` (3,)."""
        n = np.cross(self.v, self.u)
        return n / np.linalg.norm(n)

    @property
    def corners(self) -> np.ndarray:
        """(4,3): origin, origin + u, origin + u + v, origin + v (a closed loop)."""
        o, u, v = self.origin, self.u, self.v
        return np.stack([o, o + u, o + u + v, o + v])

    def point(self, a, b) -> np.ndarray:
        """World point(s) at texture fractions ``a, b`` (broadcast) -> (..., 3)."""
        a, b = np.asarray(a, float)[..., None], np.asarray(b, float)[..., None]
        return self.origin + a * self.u + b * self.v


def _texture_for(rng: np.random.Generator, w_m: float, h_m: float, px_per_m: float, kind: str, max_px: int = 4096) -> Texture:
    w = int(np.clip(round(w_m * px_per_m), 16, max_px))
    h = int(np.clip(round(h_m * px_per_m), 16, max_px))
    return Texture.from_image(texture_image(rng, w, h, kind))


def wall_quads(points: np.ndarray, z0: float, z1: float, rng: np.random.Generator, px_per_m: float, kind: str, name: str, shade=1.0) -> list[Quad]:
    """Vertical rectangles along the polyline ``points`` (K,2) from height z0 to z1.

    Each segment ``p_k -> p_{k+1}`` faces its right-hand side (seen from above): a counter-clockwise
    loop faces outwards (boxes), a clockwise loop inwards (room walls).
    """
    out = []
    pts = np.asarray(points, float)
    for k in range(len(pts) - 1):
        p0, p1 = pts[k], pts[k + 1]
        u = np.array([p1[0] - p0[0], p1[1] - p0[1], 0.0])
        v = np.array([0.0, 0.0, z0 - z1])
        tex = _texture_for(rng, float(np.linalg.norm(u)), z1 - z0, px_per_m, kind)
        s = shade[k] if isinstance(shade, (list, tuple)) else shade
        out.append(Quad([p0[0], p0[1], z1], u, v, tex, name=f"{name}{k}", shade=s))
    return out


def box_quads(center_xy, size, rng: np.random.Generator, px_per_m: float = 200.0, kind: str = "rich", yaw_deg: float = 0.0, name: str = "box") -> list[Quad]:
    """A box standing on the floor: 4 outward-facing sides and the top (5 quads).

    ``center_xy`` (2,) metres, ``size`` (sx, sy, sz), ``yaw_deg`` about +z.
    """
    sx, sy, sz = size
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    Rz = np.array([[c, -s], [s, c]])
    local = np.array([[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2], [-sx / 2, sy / 2], [-sx / 2, -sy / 2]])
    loop = local @ Rz.T + np.asarray(center_xy, float)  # counter-clockwise seen from above
    quads = wall_quads(loop, 0.0, sz, rng, px_per_m, kind, f"{name}_side", shade=[0.92, 0.8, 0.88, 0.75])
    ex, ey = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    corner = np.array([*(np.asarray(center_xy, float) - ex[:2] * sx / 2 + ey[:2] * sy / 2), sz])
    tex = _texture_for(rng, sx, sy, px_per_m, kind)
    quads.append(Quad(corner, ex * sx, -ey * sy, tex, name=f"{name}_top", shade=1.05))
    return quads


@dataclass(frozen=True, eq=False)
class Scene:
    """A static scene: rectangles plus named points of interest (e.g. the orbit target)."""

    quads: tuple[Quad, ...]
    targets: dict[str, np.ndarray] = field(default_factory=dict)
    bounds: tuple[float, float, float, float] = (0, 0, 0, 0)  # xmin, xmax, ymin, ymax of the floor
    seed: int = 0
    texture: str = "rich"


BOXES = (  # centre xy, size (sx, sy, sz), yaw: parallax for the trajectories of trajectories.py
    ((0.0, 5.0), (1.2, 1.2, 1.0), 0.0),  # orbit target
    ((-2.6, 2.5), (1.0, 0.8, 1.8), 20.0),
    ((2.8, 8.0), (1.5, 1.5, 2.5), -10.0),
    ((-1.5, 11.0), (2.0, 1.0, 1.2), 5.0),
    ((3.0, 1.0), (0.8, 0.8, 0.9), 35.0),
    ((-4.5, 7.0), (1.2, 2.0, 2.2), 0.0),
)


@functools.lru_cache(maxsize=4)
def make_scene(seed: int = 0, texture: str = "rich", floor_px_per_m: float = 128.0, wall_px_per_m: float = 64.0) -> Scene:
    """The default room: floor x∈[-8,8], y∈[-8,16] (z = 0), walls 5 m high, six boxes.

    Seeded and cached (the same arguments return the same object). ``texture`` is ``rich`` or
    ``low``. Generation takes about a second.
    """
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax, hz = -8.0, 8.0, -8.0, 16.0, 5.0
    floor_tex = _texture_for(rng, xmax - xmin, ymax - ymin, floor_px_per_m, texture)
    quads = [Quad([xmin, ymax, 0.0], [xmax - xmin, 0, 0], [0, -(ymax - ymin), 0], floor_tex, name="floor")]
    room = np.array([[xmin, ymin], [xmin, ymax], [xmax, ymax], [xmax, ymin], [xmin, ymin]])  # clockwise: faces in
    quads += wall_quads(room, 0.0, hz, rng, wall_px_per_m, texture, "wall", shade=[0.9, 1.0, 0.85, 0.95])
    for k, (c, size, yaw) in enumerate(BOXES):
        quads += box_quads(c, size, rng, 200.0, texture, yaw, name=f"box{k}")
    targets = {"orbit_target": np.array([BOXES[0][0][0], BOXES[0][0][1], 0.5])}
    return Scene(tuple(quads), targets, (xmin, xmax, ymin, ymax), seed, texture)


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------


def _clip_near(P: np.ndarray, near: float) -> np.ndarray:
    """Clip a closed polygon (K,3) in camera coordinates to z >= near (Sutherland-Hodgman)."""
    out = []
    K = len(P)
    for k in range(K):
        a, b = P[k], P[(k + 1) % K]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out).reshape(-1, 3)


def _screen_bbox(Pc: np.ndarray, K4, width: int, height: int, near: float):
    P = _clip_near(Pc, near)
    if len(P) == 0:
        return None
    fx, fy, cx, cy = K4
    x = fx * P[:, 0] / P[:, 2] + cx
    y = fy * P[:, 1] / P[:, 2] + cy
    x0, x1 = max(0, int(np.floor(x.min())) - 1), min(width, int(np.ceil(x.max())) + 2)
    y0, y1 = max(0, int(np.floor(y.min())) - 1), min(height, int(np.ceil(y.max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, x1, y0, y1


def _sample(tex: Texture, tx: np.ndarray, ty: np.ndarray, lev: np.ndarray) -> np.ndarray:
    """Trilinear texture lookup at level-0 texel coordinates (N,) with fractional mip level (N,) -> (N,3) float32."""
    n_lev = len(tex.levels)
    lev = np.clip(lev, 0.0, n_lev - 1.0)
    l0 = np.floor(lev).astype(np.int32)
    frac = (lev - l0).astype(np.float32)
    out = np.empty((tx.size, 3), np.float32)
    W0, H0 = tex.width, tex.height

    def at(level: int, m) -> np.ndarray:
        img = tex.levels[level]
        sx, sy = img.shape[1] / W0, img.shape[0] / H0
        mx = (tx[m] + 0.5) * sx - 0.5
        my = (ty[m] + 0.5) * sy - 0.5
        n = mx.size
        cols = min(n, _REMAP_COLS)
        rows = -(-n // cols)
        # cv2.remap wants maps below 32767 columns: lay the N lookups out as (rows, cols)
        mxy = np.zeros((2, rows * cols), np.float32)
        mxy[0, :n], mxy[1, :n] = mx, my
        got = cv2.remap(img, mxy[0].reshape(rows, cols), mxy[1].reshape(rows, cols), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        return got.reshape(-1, 3)[:n].astype(np.float32)

    for level in np.unique(l0):
        m = l0 == level
        c0 = at(int(level), m)
        if level + 1 < n_lev:
            f = frac[m][:, None]
            c0 = c0 * (1.0 - f) + at(int(level) + 1, m) * f
        out[m] = c0
    return out


def render(
    scene: Scene | Sequence[Quad],
    intrins,
    R,
    t,
    width: int,
    height: int,
    extra: Sequence[Quad] = (),
    return_ids: bool = False,
    mip_bias: float = 0.0,
):
    """Render a view of the scene (plus ``extra`` quads, e.g. moving objects).

    Args:
        scene: a :class:`Scene` or a sequence of quads.
        intrins (4,): ``[fx, fy, cx, cy]`` pixels; R (3,3), t (3,): world-to-camera, OpenCV axes.
        width, height: image size in pixels.
        extra: more quads for this frame only (z-buffered with the scene).
        return_ids: also return the index of the visible quad per pixel (-1 = sky), in the order
            scene quads then ``extra``.
        mip_bias: added to the mip level (negative = sharper, more aliasing).
    Returns:
        ``image`` (H,W,3) uint8 RGB, ``depth`` (H,W) float32 z-depth in metres (``inf`` where no
        surface is hit), and ``ids`` (H,W) int32 if ``return_ids``.
    """
    quads = list(scene.quads if isinstance(scene, Scene) else scene) + list(extra)
    R = np.asarray(R, np.float64).reshape(3, 3)
    t = np.asarray(t, np.float64).reshape(3)
    fx, fy, cx, cy = (float(v) for v in np.asarray(intrins, np.float64).reshape(4))
    C = -R.T @ t
    zbuf = np.full((height, width), np.inf, np.float32)
    ids = np.full((height, width), -1, np.int32)
    TX = np.zeros((height, width), np.float32)
    TY = np.zeros((height, width), np.float32)
    LV = np.zeros((height, width), np.float32)
    boxes: dict[int, tuple[int, int, int, int]] = {}
    for qi, q in enumerate(quads):
        if not q.two_sided and float(q.normal @ (C - q.origin)) <= 0:
            continue  # back face
        Pc = q.corners @ R.T + t
        bb = _screen_bbox(Pc, (fx, fy, cx, cy), width, height, NEAR)
        if bb is None:
            continue
        x0, x1, y0, y1 = bb
        o, u, v = R @ q.origin + t, R @ q.u, R @ q.v
        n = np.cross(u, v)
        xs = np.arange(x0, x1, dtype=np.float32)[None, :] + np.float32(0.5)  # pixel centres
        ys = np.arange(y0, y1, dtype=np.float32)[:, None] + np.float32(0.5)
        # every dot product with the ray d = ((x-cx)/fx, (y-cy)/fy, 1) is linear in (x, y)
        def lin(w):
            return np.float32(w[0] / fx), np.float32(w[1] / fy), np.float32(w[2] - w[0] * cx / fx - w[1] * cy / fy)

        A, B, Cn = lin(n)
        den = A * xs + B * ys + Cn
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.float32(1.0) / den
            s = np.float32(n @ o) * inv  # z-depth of the hit (d has z = 1)
        Au, Bu, Cu = lin(u)
        Av, Bv, Cv = lin(v)
        Pu = Au * xs + Bu * ys + Cu
        Pv = Av * xs + Bv * ys + Cv
        uu, vv = np.float32(u @ u), np.float32(v @ v)
        a = (s * Pu - np.float32(u @ o)) / uu
        b = (s * Pv - np.float32(v @ o)) / vv
        zb = zbuf[y0:y1, x0:x1]
        hit = (s > NEAR) & (a >= 0) & (a < 1) & (b >= 0) & (b < 1) & (s < zb)
        if not hit.any():
            continue
        W0, H0 = q.texture.width, q.texture.height
        # analytic texel footprint: d a / d x = s (Au - Pu A / den) / |u|^2, etc.
        sw, sh = s * np.float32(W0) / uu, s * np.float32(H0) / vv
        dax, day = sw * (Au - Pu * A * inv), sw * (Bu - Pu * B * inv)
        dbx, dby = sh * (Av - Pv * A * inv), sh * (Bv - Pv * B * inv)
        fp2 = np.maximum(dax * dax + dbx * dbx, day * day + dby * dby)
        zb[hit] = s[hit]
        ids[y0:y1, x0:x1][hit] = qi
        TX[y0:y1, x0:x1][hit] = a[hit] * W0 - 0.5
        TY[y0:y1, x0:x1][hit] = b[hit] * H0 - 0.5
        LV[y0:y1, x0:x1][hit] = 0.5 * np.log2(np.maximum(fp2[hit], 1e-12)) + mip_bias
        boxes[qi] = bb
    image = np.empty((height, width, 3), np.uint8)
    image[:] = SKY_RGB
    for qi, (x0, x1, y0, y1) in boxes.items():
        sub = ids[y0:y1, x0:x1]
        yy, xx = np.nonzero(sub == qi)
        if yy.size == 0:
            continue
        yy += y0
        xx += x0
        q = quads[qi]
        col = _sample(q.texture, TX[yy, xx], TY[yy, xx], LV[yy, xx])
        if q.shade != 1.0:
            col *= q.shade
        image[yy, xx] = np.clip(col, 0, 255).astype(np.uint8)
    if return_ids:
        return image, zbuf, ids
    return image, zbuf
