"""Drawing people as opaque meshes into a rendered scene view, z-tested against the scene's depth.

:func:`rasterize` is a vectorised z-buffer triangle rasteriser (numpy): back faces are culled,
faces with a vertex behind the near plane are dropped, and for every remaining triangle the pixel
centres inside its screen bounding box are tested with edge functions. Triangles are grouped by
bounding-box size (powers of two) so each group is one array operation; the nearest candidate per
pixel wins (perspective-correct depth, ``1/z`` interpolated linearly on the screen). Pixel
conventions are those of :mod:`slahmr.synth.scene`: pixel (row i, column j) has its centre at
``(j + 0.5, i + 0.5)``.

:func:`composite` draws the winners over the scene image where they are nearer than the scene
depth, so boxes and walls hide people and people hide each other and the background. Colours are
flat-shaded per face (Lambert, a fixed light in the world) from per-vertex clothing colours: every
vertex takes the colour of the body part whose joint dominates its skinning weights (skin for head
and hands, a shirt, trousers, shoes), a seeded palette per person.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

NEAR = 0.05
# SMPL joint -> body part: 0 skin, 1 shirt, 2 trousers, 3 shoes
PART_OF_JOINT = np.array([2, 2, 2, 1, 2, 2, 1, 3, 3, 1, 3, 3, 0, 1, 1, 0, 1, 1, 1, 1, 0, 0])
SKIN_TONES = np.array([[236, 188, 160], [214, 160, 120], [176, 120, 84], [120, 80, 56], [90, 60, 42]], float)
LIGHT_WORLD = np.array([0.3, -0.5, 0.81])  # towards the light, world z up


@dataclass(frozen=True)
class Raster:
    """Nearest triangle per pixel: ``depth`` (H,W) float32 (inf = none), ``mesh`` (H,W) int16 index of
    the mesh (-1 = none), ``face`` (H,W) int32 face index within its mesh, and ``coverage`` (M,) the
    number of pixels each mesh would cover on its own (before occlusion by the other meshes)."""

    depth: np.ndarray
    mesh: np.ndarray
    face: np.ndarray
    coverage: np.ndarray


def _pow2_ceil(x: np.ndarray) -> np.ndarray:
    return (1 << np.ceil(np.log2(np.maximum(x, 1))).astype(np.int64)).astype(np.int64)


def rasterize(meshes: list[np.ndarray | None], faces: np.ndarray, intrins, width: int, height: int,
              max_candidates: int = 1_500_000) -> Raster:
    """Z-buffer several triangle meshes that share one face list.

    Args:
        meshes: per mesh, vertices (V, 3) in **camera** coordinates (OpenCV axes), or None (absent).
        faces (F, 3): triangles, counter-clockwise seen from outside (outward normals).
        intrins (4,): fx, fy, cx, cy pixels.
    Returns:
        a :class:`Raster`.
    """
    fx, fy, cx, cy = (float(v) for v in np.asarray(intrins, float).reshape(4))
    M = len(meshes)
    depth = np.full(height * width, np.inf, np.float32)
    mesh_id = np.full(height * width, -1, np.int16)
    face_id = np.full(height * width, -1, np.int32)
    coverage = np.zeros(M, np.int64)
    pix_all, z_all, m_all, f_all = [], [], [], []
    for m, V in enumerate(meshes):
        if V is None:
            continue
        tri = V[faces]  # (F, 3, 3)
        z = tri[..., 2]
        ok = (z > NEAR).all(1)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        ok &= np.einsum("fi,fi->f", n, tri[:, 0]) < 0  # facing the camera (camera at the origin)
        fidx = np.flatnonzero(ok)
        if fidx.size == 0:
            continue
        tri, z = tri[fidx], z[fidx]
        u = fx * tri[..., 0] / z + cx
        v = fy * tri[..., 1] / z + cy
        j0 = np.clip(np.ceil(u.min(1) - 0.5), 0, width).astype(np.int64)
        j1 = np.clip(np.floor(u.max(1) - 0.5), -1, width - 1).astype(np.int64)
        i0 = np.clip(np.ceil(v.min(1) - 0.5), 0, height).astype(np.int64)
        i1 = np.clip(np.floor(v.max(1) - 0.5), -1, height - 1).astype(np.int64)
        bw, bh = j1 - j0 + 1, i1 - i0 + 1
        area = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
        vis = (bw > 0) & (bh > 0) & (np.abs(area) > 1e-12)
        sw, sh = _pow2_ceil(bw), _pow2_ceil(bh)
        key = sw * 100_000 + sh
        for k in np.unique(key[vis]):
            sel = np.flatnonzero(vis & (key == k))
            gw, gh = int(k // 100_000), int(k % 100_000)
            dj, di = np.meshgrid(np.arange(gw), np.arange(gh))
            dj, di = dj.ravel(), di.ravel()
            per = max(1, max_candidates // (gw * gh))
            for a in range(0, sel.size, per):
                s = sel[a : a + per]
                jj = j0[s, None] + dj[None]
                ii = i0[s, None] + di[None]
                inside_box = (dj[None] < bw[s, None]) & (di[None] < bh[s, None])
                px, py = jj + 0.5, ii + 0.5
                us, vs = u[s], v[s]
                inv = 1.0 / area[s]
                w0 = ((us[:, 1, None] - px) * (vs[:, 2, None] - py) - (us[:, 2, None] - px) * (vs[:, 1, None] - py)) * inv[:, None]
                w1 = ((us[:, 2, None] - px) * (vs[:, 0, None] - py) - (us[:, 0, None] - px) * (vs[:, 2, None] - py)) * inv[:, None]
                w2 = 1.0 - w0 - w1
                inside = inside_box & (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
                if not inside.any():
                    continue
                rows, cols = np.nonzero(inside)
                zs = z[s][rows]
                invz = w0[rows, cols] / zs[:, 0] + w1[rows, cols] / zs[:, 1] + w2[rows, cols] / zs[:, 2]
                pix_all.append(ii[rows, cols] * width + jj[rows, cols])
                z_all.append((1.0 / invz).astype(np.float32))
                m_all.append(np.full(rows.size, m, np.int16))
                f_all.append(fidx[s][rows].astype(np.int32))
    if pix_all:
        pix, zz, mm, ff = (np.concatenate(a) for a in (pix_all, z_all, m_all, f_all))
        order = np.lexsort((zz, pix))
        pix_o = pix[order]
        first = np.concatenate([[True], pix_o[1:] != pix_o[:-1]])
        win = order[first]
        depth[pix[win]] = zz[win]
        mesh_id[pix[win]] = mm[win]
        face_id[pix[win]] = ff[win]
        own = np.unique(pix.astype(np.int64) * max(M, 1) + mm)
        coverage = np.bincount((own % max(M, 1)).astype(np.int64), minlength=M)
    return Raster(depth.reshape(height, width), mesh_id.reshape(height, width), face_id.reshape(height, width), coverage)


def part_labels(weights: np.ndarray) -> np.ndarray:
    """Body part (V,) of each vertex from its skinning weights (V, 22): the dominant joint's part."""
    return PART_OF_JOINT[np.asarray(weights).argmax(1)]


def palette(rng: np.random.Generator) -> np.ndarray:
    """A person's colours (4, 3) float RGB: skin, shirt, trousers, shoes."""
    skin = SKIN_TONES[rng.integers(len(SKIN_TONES))]
    h = rng.uniform()
    shirt = np.array(colorsys.hsv_to_rgb(h, rng.uniform(0.35, 0.9), rng.uniform(0.45, 0.95))) * 255
    trousers = np.array(colorsys.hsv_to_rgb((h + rng.uniform(0.3, 0.7)) % 1, rng.uniform(0.2, 0.7), rng.uniform(0.15, 0.55))) * 255
    shoes = np.full(3, rng.uniform(20, 70))
    return np.stack([skin, shirt, trousers, shoes])


def face_colors(parts: np.ndarray, faces: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """Base colour (F, 3) of every face: the colour of its first vertex's part."""
    return colors[parts[faces[:, 0]]]


def composite(image: np.ndarray, scene_depth: np.ndarray, raster: Raster, meshes_cam: list[np.ndarray | None],
              faces: np.ndarray, base_colors: list[np.ndarray | None], light_cam: np.ndarray,
              ambient: float = 0.35) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw the raster over the scene where it is nearer than ``scene_depth``.

    Args:
        image (H,W,3) uint8, scene_depth (H,W): the scene view; meshes_cam: vertices per mesh in
        camera coordinates (as given to :func:`rasterize`); base_colors: (F, 3) per mesh;
        light_cam (3,): unit direction towards the light in camera coordinates.
    Returns:
        ``(image, ids, depth)``: the composited image, ``ids`` (H,W) int16 the visible person
        (-1 = scene) and the combined depth (H,W).
    """
    front = (raster.mesh >= 0) & (raster.depth < scene_depth)
    out = image.copy()
    ids = np.where(front, raster.mesh, -1).astype(np.int16)
    depth = np.where(front, raster.depth, scene_depth).astype(np.float32)
    for m, V in enumerate(meshes_cam):
        if V is None:
            continue
        sel = front & (raster.mesh == m)
        if not sel.any():
            continue
        f = raster.face[sel]
        tri = V[faces[f]]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        shade = ambient + (1 - ambient) * np.clip(n @ light_cam, 0.0, 1.0)
        out[sel] = np.clip(base_colors[m][f] * shade[:, None], 0, 255).astype(np.uint8)
    return out, ids, depth
