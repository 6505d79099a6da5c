"""The ground plane of a chunk, in SfM units, from the static scene's sparse points.

The cameras step keeps the SfM points of the chosen model (``points/*`` in ``cameras.h5``, the
chunk's world: the first camera's frame, SfM units). The dominant ground is the plane

    n · X = d      (n unit, pointing up; X in the SfM world)

fitted to those points by RANSAC and refined by least squares on its inliers, with three
constraints that separate it from the rest of a scene:

* its normal agrees with the **people's up** (SMPL's body +y axis of the tracker's camera-frame
  root orientations, mapped to the world with the cameras; without tracks the cameras' mean
  −y axis, with a wider tolerance: a camera may look down);
* every camera is **above** it (height ``n · c − d > 0``): a ceiling or a plane behind the
  cameras is not the ground;
* it is a plane, not a slab of clutter: its inliers stand out of the neighbouring slabs of the
  same thickness (``contrast``). Among the planes that pass, the **lowest** one with a fair share
  of the support is the ground (a box or table top is higher than the floor it stands on).

The metric world of the fits is α × the SfM world, so the metric floor is ``n · X = α d``; a
point on the floor at metric camera-frame position ``x_c`` in a camera ``(R, t)`` (``x_c = R X
+ α t``) gives ``α = n · (Rᵀ x_c) / (d − n · c)`` with ``c = −Rᵀ t`` (the fits' closed form:
:func:`slahmr.optim.ground.alpha_per_frame`).

Everything here is pure numpy; :func:`read_ground` is the reader for the fits.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..geometry import camera_centers


@dataclass(frozen=True)
class Ground:
    """A ground plane ``n · X = d`` in the SfM world of a chunk (SfM units), and its support."""

    normal: np.ndarray  # (3,) unit, pointing up
    offset: float  # d
    inliers: int
    inlier_fraction: float  # of the points used (after the track-length and error filters)
    rms: float  # RMS point-to-plane residual of the inliers, SfM units
    rms_rel: float  # rms / the median camera height
    contrast: float  # inliers / mean count of the neighbouring slabs of the same thickness
    threshold: float  # RANSAC inlier threshold, SfM units
    camera_height: tuple[float, float, float]  # min, median, max camera height over the plane, SfM units
    up: np.ndarray  # (3,) the up direction the normal was checked against (world)
    up_source: str  # tracks | cameras
    up_angle_deg: float  # angle between the normal and `up`

    def height(self, X: np.ndarray) -> np.ndarray:
        """Signed height of points (...,3) over the plane (SfM units; negative below)."""
        return np.asarray(X, float) @ self.normal - self.offset

    def camera_heights(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Height (T,) of the camera centres of world-to-camera ``R (T,3,3)``, ``t (T,3)`` (SfM units)."""
        return self.height(camera_centers(np.asarray(R, float), np.asarray(t, float)))


@dataclass(frozen=True)
class GroundFit:
    """The outcome of :func:`fit_ground`: a plane, or none with the reason."""

    ground: Ground | None
    status: str  # found | none
    reason: str  # why there is none ('' when found)
    n_points: int  # points used (after filtering)
    planes: list  # every candidate plane tried: dicts of normal, offset, inliers, contrast, verdict


# ------------------------------------------------------------------------------- up directions


def people_up(R_w2c: np.ndarray, root_R: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray | None, float, int]:
    """The people's mean up direction in the world, from camera-frame root orientations.

    SMPL's body +y axis is up; in the camera it is the second column of the root rotation, in
    the world ``R_w2cᵀ`` of it.

    Args:
        R_w2c (T,3,3): world-to-camera rotations of the chunk's frames.
        root_R (B,T,3,3): camera-frame root rotations of the tracks at those frames.
        detected (B,T): where the root orientation is an observation.
    Returns:
        ``(up (3,) or None without detections, spread_deg, n)``: the normalised mean, the mean
        angle of the individual ups to it, and the number of detections used.
    """
    R_w2c, root_R = np.asarray(R_w2c, float), np.asarray(root_R, float)
    det = np.asarray(detected, bool)
    if not det.any():
        return None, float("nan"), 0
    up_cam = root_R[..., :, 1]  # (B,T,3)
    up_w = np.einsum("tji,btj->bti", R_w2c, up_cam)[det]
    m = up_w.mean(0)
    if np.linalg.norm(m) < 1e-6:
        return None, float("nan"), int(det.sum())
    m /= np.linalg.norm(m)
    spread = float(np.degrees(np.arccos(np.clip(up_w @ m, -1, 1))).mean())
    return m, spread, int(det.sum())


def camera_up(R_w2c: np.ndarray) -> np.ndarray:
    """The cameras' mean −y axis (image up) in the world (3,), from ``R_w2c (T,3,3)``."""
    m = -np.asarray(R_w2c, float)[:, 1, :].mean(0)
    return m / np.linalg.norm(m)


# ------------------------------------------------------------------------------------- planes


def fit_plane(X: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through points ``X (N,3)``, N ≥ 3: ``(n (3,) unit, d)`` with ``n · X ≈ d``."""
    X = np.asarray(X, float)
    c = X.mean(0)
    n = np.linalg.svd(X - c, full_matrices=False)[2][-1]
    return n, float(n @ c)


def _slab_contrast(r: np.ndarray, tau: float, slabs: int = 5) -> float:
    """Points within ``tau`` of the plane over the mean count of the slabs of width ``2 tau`` on
    either side (centres ``±2k tau``, k = 1..slabs); r (N,) are signed residuals."""
    inl = int((np.abs(r) <= tau).sum())
    k = np.r_[-slabs:0, 1 : slabs + 1]
    counts = [int((np.abs(r - 2 * j * tau) <= tau).sum()) for j in k]
    return inl / max(float(np.mean(counts)), 1.0)


def _ransac_up_planes(X: np.ndarray, up: np.ndarray, cos_tol: float, tau: float, iterations: int, rng: np.random.Generator):
    """Best plane (normal within the tolerance of ``up``) of ``iterations`` 3-point samples.

    Returns ``(n, d, inlier mask)`` or None when no sample has an admissible normal.
    """
    N = len(X)
    idx = rng.integers(0, N, size=(iterations, 3))
    a, b, c = X[idx[:, 0]], X[idx[:, 1]], X[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n = n[ok] / norm[ok, None]
    a = a[ok]
    n *= np.sign(n @ up)[:, None] + (n @ up == 0)[:, None]  # orient up
    good = n @ up >= cos_tol
    if not good.any():
        return None
    n, a = n[good], a[good]
    d = np.einsum("ij,ij->i", n, a)
    best, best_count = -1, -1
    for s in range(0, len(n), 256):  # (chunk, N) residuals at a time
        cnt = (np.abs(X @ n[s : s + 256].T - d[s : s + 256]) <= tau).sum(0)
        k = int(np.argmax(cnt))
        if cnt[k] > best_count:  # first best wins: deterministic
            best, best_count = s + k, int(cnt[k])
    nb, db = n[best], float(d[best])
    return nb, db, np.abs(X @ nb - db) <= tau


def _refine(X: np.ndarray, n: np.ndarray, d: float, tau: float, up: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, float, np.ndarray]:
    """Least squares on the inliers, re-selected ``rounds`` times; the normal stays oriented up."""
    inl = np.abs(X @ n - d) <= tau
    for _ in range(rounds):
        if inl.sum() < 3:
            break
        n2, d2 = fit_plane(X[inl])
        if n2 @ up < 0:
            n2, d2 = -n2, -d2
        new = np.abs(X @ n2 - d2) <= tau
        n, d = n2, d2
        if np.array_equal(new, inl):
            break
        inl = new
    return n, d, np.abs(X @ n - d) <= tau


def scene_scale(X: np.ndarray, C: np.ndarray) -> float:
    """Median distance of the points ``X (N,3)`` to their nearest camera centre ``C (T,3)``."""
    X, C = np.asarray(X, float), np.asarray(C, float)
    d2 = ((X[:, None, :] - C[None, ::max(1, len(C) // 50), :]) ** 2).sum(-1)  # at most ~50 centres
    return float(np.median(np.sqrt(d2.min(1))))


def fit_ground(
    X: np.ndarray,
    C: np.ndarray,
    up: np.ndarray | None,
    up_source: str,
    params: dict,
    seed: int = 0,
) -> GroundFit:
    """The ground plane under the cameras (module docstring), or none with a reason.

    Args:
        X (N,3): static scene points (SfM world and units), already filtered.
        C (T,3): camera centres of the chunk (same world).
        up (3,): the people's up (``up_source='tracks'``) or the cameras' (``'cameras'``); None
            gives no ground.
        params: ``steps.cameras.ground`` (``config.step_params('cameras')['ground']``).
        seed: RANSAC seed (same inputs, same plane).
    """
    p = params
    X, C = np.asarray(X, float).reshape(-1, 3), np.asarray(C, float).reshape(-1, 3)
    N = len(X)

    def none(reason: str, planes=()) -> GroundFit:
        return GroundFit(None, "none", reason, N, list(planes))

    if up is None:
        return none("no up direction")
    if N < p["min_points"]:
        return none(f"too few scene points ({N} < min_points {p['min_points']}): texture-poor scene, or no SfM model")
    up = np.asarray(up, float) / np.linalg.norm(up)
    tol = p["up_tolerance_deg"] if up_source == "tracks" else p["up_tolerance_cameras_deg"]
    cos_tol = float(np.cos(np.radians(tol)))
    scale = scene_scale(X, C)
    tau = p["threshold_rel"] * scale
    rng = np.random.default_rng(seed)
    pool = np.ones(N, bool)
    planes: list[dict] = []
    accepted: list[tuple[np.ndarray, float, np.ndarray, float]] = []
    for _ in range(p["max_planes"]):  # sequential RANSAC over the up-facing planes
        if pool.sum() < max(3, p["min_inliers"]):
            break
        idx = np.flatnonzero(pool)
        hyp = _ransac_up_planes(X[idx], up, cos_tol, tau, p["iterations"], rng)
        if hyp is None:
            break
        n, d, _ = _refine(X[idx], hyp[0], hyp[1], tau, up)
        inl = np.abs(X @ n - d) <= tau  # over all points: the slab's support
        r = X @ n - d
        contrast = _slab_contrast(r, tau)
        h = C @ n - d
        angle = float(np.degrees(np.arccos(np.clip(n @ up, -1, 1))))
        verdict = "ok"
        if inl.sum() < p["min_inliers"]:
            verdict = f"{int(inl.sum())} inliers < min_inliers {p['min_inliers']}"
        elif inl.sum() < p["min_inlier_fraction"] * N:
            verdict = f"inlier fraction {inl.sum() / N:.3f} < {p['min_inlier_fraction']}"
        elif contrast < p["min_contrast"]:
            verdict = f"contrast {contrast:.2f} < {p['min_contrast']} (clutter, not a plane)"
        elif angle > tol:
            verdict = f"normal {angle:.1f} deg from the {up_source}' up > {tol}"
        elif h.min() <= 3 * tau:
            verdict = "not below every camera"
        planes.append({"normal": [float(v) for v in n], "offset": float(d), "inliers": int(inl.sum()), "contrast": round(contrast, 2),
                       "angle_deg": round(angle, 2), "verdict": verdict})
        if verdict == "ok":
            accepted.append((n, d, inl, contrast))
        pool &= np.abs(r) > 3 * tau  # the plane's noise tails too: the next round looks for another plane
        if inl[idx].sum() < p["min_inliers"]:
            break  # the remaining points hold no plane worth another round
    if not accepted:
        reasons = "; ".join(pl["verdict"] for pl in planes) or f"no sample with a normal within {tol} deg of the up"
        return none(f"no ground plane ({reasons})", planes)
    most = max(int(a[2].sum()) for a in accepted)
    # the lowest plane with a fair share of the support: the floor under a box or a table
    n, d, inl, contrast = max((a for a in accepted if a[2].sum() >= p["lower_plane_share"] * most), key=lambda a: float(np.median(C @ a[0] - a[1])))
    res = X[inl] @ n - d
    h = C @ n - d
    rms = float(np.sqrt((res**2).mean()))
    g = Ground(
        normal=n,
        offset=float(d),
        inliers=int(inl.sum()),
        inlier_fraction=float(inl.sum() / N),
        rms=rms,
        rms_rel=rms / float(np.median(h)),
        contrast=float(contrast),
        threshold=float(tau),
        camera_height=(float(h.min()), float(np.median(h)), float(h.max())),
        up=up,
        up_source=up_source,
        up_angle_deg=float(np.degrees(np.arccos(np.clip(n @ up, -1, 1)))),
    )
    return GroundFit(g, "found", "", N, planes)


def chunk_ground(
    xyz: np.ndarray,
    track_length: np.ndarray,
    error: np.ndarray,
    tri_angle_deg: np.ndarray,
    R_w2c: np.ndarray,
    t_w2c: np.ndarray,
    params: dict,
    seed: int = 0,
    root_R: np.ndarray | None = None,
    detected: np.ndarray | None = None,
) -> dict:
    """The ``ground`` attribute of a chunk: filter the points, choose the up, fit.

    Args:
        xyz (P,3), track_length (P,), error (P,), tri_angle_deg (P,): the chunk's SfM points (its
            world and units) and their quality.
        R_w2c (T,3,3), t_w2c (T,3): the chunk's cameras.
        params: ``steps.cameras.ground``; seed: RANSAC seed.
        root_R (B,T,3,3), detected (B,T): the tracks' camera-frame root rotations at the chunk's
            frames and where they are observed; None (no tracks, or tracks without body
            parameters) takes the cameras' up.
    Returns:
        the attribute (:func:`ground_attr`) with ``up_spread_deg`` and ``up_detections`` added.
    """
    if len(xyz) == 0:
        return no_ground("no scene points: no SfM model was kept (static, rotation-only or texture-poor clip, or imported cameras)")
    use = ((np.asarray(track_length) >= params["min_track_length"]) & (np.asarray(error) <= params["max_point_error_px"])
           & (np.asarray(tri_angle_deg) >= params["min_tri_angle_deg"]))
    up, spread, n_det, note = None, float("nan"), 0, None
    cam_up = camera_up(R_w2c)
    if root_R is not None and detected is not None:
        up, spread, n_det = people_up(R_w2c, root_R, detected)
        if up is not None and up @ cam_up < 0:  # people upside down in the image: root orientations unset (zeros)
            note = f"the tracks' up is {np.degrees(np.arccos(np.clip(up @ cam_up, -1, 1))):.0f} deg from the cameras' up: their root orientations look unset; used the cameras' up"
            up = None
    source = "tracks" if up is not None else "cameras"
    if up is None:
        up = cam_up
    fit = fit_ground(np.asarray(xyz)[use], camera_centers(np.asarray(R_w2c, float), np.asarray(t_w2c, float)), up, source, params, seed)
    out = ground_attr(fit)
    out.update(up_spread_deg=spread if np.isfinite(spread) else None, up_detections=n_det, up_note=note)
    if fit.ground is None:
        out.update(up=[float(v) for v in up], up_source=source)
    return out


# ------------------------------------------------------------------------------ scale from feet


# ------------------------------------------------------------------------------------ storage


def ground_attr(fit: GroundFit) -> dict:
    """The ``ground`` attribute of cameras.h5 (JSON) for a fit."""
    out = {"status": fit.status, "reason": fit.reason, "n_points": fit.n_points, "planes": fit.planes}
    if fit.ground is not None:
        g = asdict(fit.ground)
        g["normal"] = [float(v) for v in fit.ground.normal]
        g["up"] = [float(v) for v in fit.ground.up]
        g["camera_height"] = list(g["camera_height"])
        out.update(g)
    return out


def no_ground(reason: str) -> dict:
    """The ``ground`` attribute when no fit was attempted (no points: static, rotation-only, imports)."""
    return ground_attr(GroundFit(None, "none", reason, 0, []))


def read_ground(cameras) -> Ground | None:
    """The ground of a cameras artifact (:func:`slahmr.artifacts.read` of ``cameras.h5``), or None
    when the step found none (``cameras.attrs['ground']['reason']`` says why) or the file has no
    ground (written by another tool). ``normal`` and ``offset`` are the plane; the support
    statistics are optional (another writer may know a floor without them: NaN / 0 / unknown)."""
    a = cameras.attrs.get("ground")
    if a is None or a.get("status") != "found":
        return None
    nan = float("nan")
    return Ground(
        normal=np.asarray(a["normal"], float),
        offset=float(a["offset"]),
        inliers=int(a.get("inliers", 0)),
        inlier_fraction=float(a.get("inlier_fraction", nan)),
        rms=float(a.get("rms", nan)),
        rms_rel=float(a.get("rms_rel", nan)),
        contrast=float(a.get("contrast", nan)),
        threshold=float(a.get("threshold", nan)),
        camera_height=tuple(float(v) for v in a.get("camera_height", (nan, nan, nan))),
        up=np.asarray(a.get("up", a["normal"]), float),
        up_source=str(a.get("up_source", "unknown")),
        up_angle_deg=float(a.get("up_angle_deg", nan)),
    )
