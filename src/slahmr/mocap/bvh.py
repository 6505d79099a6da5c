"""BVH motion files: a small vectorised reader, forward kinematics and a writer.

Why not a package: ``pybvh`` 0.9 is as fast on the CMU files but refuses position channels on
non-root joints (every Bandai-Namco joint has six channels), and ``bvhio`` 1.5 is correct but
evaluates poses frame by frame in Python (19-50x slower, see ``bench/mocap_bvh.py`` and
``docs/benchmarks.md``) and pins ``pyglm`` exactly. The format is small; this module reads it in one pass and does the kinematics for all
frames at once with :func:`slahmr.body.kinematics.forward_kinematics`.

Conventions (the common reading of the format, also Blender's and bvhio's):

* each joint's local transform is ``T(translation) R`` with ``R`` the product of the elementary
  rotations **in the order the channels list them** (``Zrotation Xrotation Yrotation`` ->
  ``R = Rz Rx Ry``), angles in degrees, acting on column vectors;
* ``translation`` is the joint's ``OFFSET``; position channels, on any joint, **replace** the
  offset along the axes they name (this is what makes the Bandai-Namco files, where every joint
  repeats its offset in its position channels, come out right: adding would double the offsets);
* ``End Site`` offsets give points (not joints) after their parent joint;
* values are in the file's units; :mod:`slahmr.mocap.retarget` scales and re-orients them.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from .. import InputError
from ..body.kinematics import forward_kinematics

_AXES = "XYZ"


@dataclass(frozen=True)
class BvhSkeleton:
    """The ``HIERARCHY`` part: joints in file order (parents before children)."""

    names: tuple[str, ...]
    parents: tuple[int, ...]  # -1 for the root
    offsets: np.ndarray  # (J, 3) OFFSET of each joint, file units
    channels: tuple[tuple[str, ...], ...]  # per joint, e.g. ("Xposition", ..., "Yrotation")
    end_parents: tuple[int, ...] = ()  # joint index of each End Site
    end_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (E, 3)

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r} in this skeleton") from None

    def channel_start(self) -> np.ndarray:
        """(J,) column of each joint's first channel in a frame row."""
        return np.cumsum([0] + [len(c) for c in self.channels[:-1]])

    def rotation_order(self, j: int) -> str:
        """The joint's rotation axes in channel order, e.g. ``"ZXY"`` ("" if it has none)."""
        return "".join(c[0].upper() for c in self.channels[j] if c.lower().endswith("rotation"))

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions with zero channels: the accumulated offsets."""
        return accumulate_offsets(self.offsets, self.parents)


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file: skeleton, raw channel values (T, C) and the frame time (s)."""

    skeleton: BvhSkeleton
    values: np.ndarray  # (T, C) float64, channel values as written (degrees, file units)
    frame_time: float
    source: str = ""

    @property
    def num_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def frames(self, index) -> BvhMotion:
        """A copy with a subset of frames (slice or index array)."""
        return replace(self, values=self.values[index])

    def local_rotations(self) -> np.ndarray:
        """(T, J, 3, 3) local rotation of every joint (identity where a joint has no rotation channels)."""
        sk = self.skeleton
        T = self.num_frames
        out = np.tile(np.eye(3), (T, sk.num_joints, 1, 1))
        start = sk.channel_start()
        by_order: dict[str, list[tuple[int, list[int]]]] = {}
        for j, chans in enumerate(sk.channels):
            cols = [start[j] + k for k, c in enumerate(chans) if c.lower().endswith("rotation")]
            if cols:
                by_order.setdefault(sk.rotation_order(j), []).append((j, cols))
        for order, items in by_order.items():
            joints = [j for j, _ in items]
            cols = np.array([c for _, c in items])  # (n, k)
            ang = self.values[:, cols]  # (T, n, k)
            out[:, joints] = euler_to_rotmat(ang, order)
        return out

    def local_translations(self) -> np.ndarray:
        """(T, J, 3) local translation of every joint: its offset, replaced by position channels."""
        sk = self.skeleton
        out = np.broadcast_to(sk.offsets, (self.num_frames, sk.num_joints, 3)).copy()
        start = sk.channel_start()
        for j, chans in enumerate(sk.channels):
            for k, c in enumerate(chans):
                if c.lower().endswith("position"):
                    out[:, j, _AXES.index(c[0].upper())] = self.values[:, start[j] + k]
        return out

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations (T, J, 3, 3) and positions (T, J, 3) of the joints, file units."""
        return fk_local(self.local_rotations(), self.local_translations(), self.skeleton.parents)

    def end_sites(self, world: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(T, E, 3) End Site positions."""
        G, P = world if world is not None else self.world()
        ep = list(self.skeleton.end_parents)
        return P[:, ep] + np.einsum("teij,ej->tei", G[:, ep], self.skeleton.end_offsets)


def accumulate_offsets(offsets: np.ndarray, parents: tuple[int, ...]) -> np.ndarray:
    """(..., J, 3) positions from (..., J, 3) offsets by summing along each joint's ancestors."""
    J = len(parents)
    A = np.zeros((J, J))
    for j in range(J):
        k = j
        while k >= 0:
            A[j, k] = 1.0
            k = parents[k]
    return np.einsum("jk,...kc->...jc", A, offsets)


def fk_local(local_rotmats: np.ndarray, local_trans: np.ndarray, parents: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics with per-frame local translations (position channels), numpy float64.

    Args:
        local_rotmats (...xJx3x3), local_trans (...xJx3): each joint's transform relative to its
            parent (root: relative to the world).
    Returns:
        ``(global_rotmats (...xJx3x3), positions (...xJx3))``.
    """
    rest = accumulate_offsets(local_trans, parents)  # the pose with identity rotations
    G, P = forward_kinematics(torch.from_numpy(np.ascontiguousarray(local_rotmats)), torch.from_numpy(rest), tuple(parents))
    return G.numpy(), P.numpy()


def euler_to_rotmat(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in channel order to rotation matrices: ``R = R_a1 R_a2 R_a3``.

    Args:
        angles_deg (...xK): angles (degrees) about the axes of ``order`` (e.g. ``"ZXY"``), K = len(order).
    Returns:
        (...x3x3).
    """
    a = np.radians(np.asarray(angles_deg, dtype=float))
    R = np.broadcast_to(np.eye(3), (*a.shape[:-1], 3, 3))
    for k, ax in enumerate(order.upper()):
        R = R @ _elementary(ax, a[..., k])
    return np.ascontiguousarray(R)


def _elementary(axis: str, ang: np.ndarray) -> np.ndarray:
    """(...) angles (radians) -> (...x3x3) rotations about one coordinate axis."""
    c, s = np.cos(ang), np.sin(ang)
    o, z = np.ones_like(c), np.zeros_like(c)
    m = {"X": (o, z, z, z, c, -s, z, s, c), "Y": (c, z, s, z, o, z, -s, z, c), "Z": (c, -s, z, s, c, z, z, z, o)}[axis]
    return np.stack(m, -1).reshape(*ang.shape, 3, 3)


def rotmat_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_to_rotmat` for three distinct axes: (...x3x3) -> (...x3) degrees."""
    R = np.asarray(R, dtype=float)
    eul = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler(order.upper(), degrees=True)
    return eul.reshape(*R.shape[:-2], 3)


# ------------------------------------------------------------------------------------------
# Reading
# ------------------------------------------------------------------------------------------

_CHANNEL = re.compile(r"^[XYZ](position|rotation)$", re.IGNORECASE)


def read_bvh(path: str | os.PathLike) -> BvhMotion:
    """Read a BVH file. Raises :class:`~slahmr.InputError` naming the file and line on bad input."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except FileNotFoundError:
        raise InputError(f"{path}: BVH file not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a .bvh file") from None
    return parse_bvh(text, str(path))


def parse_bvh(text: str, where: str = "<bvh>") -> BvhMotion:
    """Parse the text of a BVH file (see the module docstring for the conventions).

    Raises :class:`~slahmr.InputError` naming ``where`` and the line (or frame) on bad input.
    """
    lines = text.splitlines()
    sk, i = _parse_hierarchy(lines, where)
    n_frames, frame_time, i = _parse_motion_header(lines, i, where)
    values = _parse_frames(lines[i:], n_frames, sk.num_channels, where)
    return BvhMotion(skeleton=sk, values=values, frame_time=frame_time, source=where)


def _err(where: str, msg: str, line: int) -> InputError:
    return InputError(f"{where}: line {line + 1}: {msg}")


def _skip_blank(lines: list[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _parse_hierarchy(lines: list[str], where: str) -> tuple[BvhSkeleton, int]:
    """The ``HIERARCHY`` section: the skeleton and the index of the line after its last ``}``."""
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_parents: list[int] = []
    end_offsets: list[list[float]] = []
    stack: list[int] = []  # joint index per open brace (-2 for an End Site block)
    pending: int | None = None  # joint (or -2) whose "{" is expected next
    i = _skip_blank(lines, 0)
    if i >= len(lines) or lines[i].strip().upper() != "HIERARCHY":
        raise _err(where, "expected 'HIERARCHY' (not a BVH file?)", min(i, max(len(lines) - 1, 0)))
    i += 1
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        key = tok[0].upper()
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                raise _err(where, f"{tok[0]} without a name", i)
            if key == "ROOT" and (stack or names):
                raise _err(where, "only one ROOT per file is supported", i)
            if key == "JOINT" and (not stack or stack[-1] < 0):
                raise _err(where, "JOINT outside a joint block", i)
            names.append(" ".join(tok[1:]))
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            pending = len(names) - 1
        elif key == "END":
            if not stack or stack[-1] < 0:
                raise _err(where, "End Site outside a joint block", i)
            end_parents.append(stack[-1])
            end_offsets.append([0.0, 0.0, 0.0])
            pending = -2
        elif key == "{":
            if pending is None:
                raise _err(where, "unexpected '{'", i)
            stack.append(pending)
            pending = None
        elif key == "}":
            if not stack:
                raise _err(where, "unbalanced '}'", i)
            stack.pop()
            if not stack:
                i += 1
                break
        elif key == "OFFSET":
            off = _offset(tok, bool(stack), where, i)
            if stack[-1] == -2:
                end_offsets[-1] = off
            else:
                offsets[stack[-1]] = off
        elif key == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise _err(where, "CHANNELS outside a joint block", i)
            channels[stack[-1]] = _channels(tok, where, i)
        else:
            raise _err(where, f"unexpected {tok[0]!r} in HIERARCHY", i)
        i += 1
    if stack or not names:
        raise _err(where, "HIERARCHY ends before its blocks close", len(lines) - 1)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{where}: joint names used twice: {dup}")
    sk = BvhSkeleton(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.asarray(offsets, float),
        channels=tuple(channels),
        end_parents=tuple(end_parents),
        end_offsets=np.asarray(end_offsets, float).reshape(-1, 3),
    )
    return sk, i


def _offset(tok: list[str], in_block: bool, where: str, i: int) -> list[float]:
    """The three numbers of an ``OFFSET`` line."""
    try:
        off = [float(v) for v in tok[1:4]]
    except ValueError:
        raise _err(where, f"bad OFFSET values {tok[1:]}", i) from None
    if len(off) != 3 or not in_block:
        raise _err(where, "OFFSET needs 3 numbers inside a block", i)
    return off


def _channels(tok: list[str], where: str, i: int) -> tuple[str, ...]:
    """The channel names of a ``CHANNELS n name...`` line, spelt ``Xposition`` / ``Zrotation``."""
    try:
        n = int(tok[1])
    except (IndexError, ValueError):
        raise _err(where, "CHANNELS needs a count", i) from None
    chans = tuple(tok[2:])
    if len(chans) != n or not all(_CHANNEL.match(c) for c in chans):
        raise _err(where, f"CHANNELS {n}: expected {n} names like Xposition/Zrotation, found {list(chans)}", i)
    if len({c.lower() for c in chans}) != n:
        raise _err(where, f"repeated channel in {list(chans)}", i)
    return tuple(c[0].upper() + c[1:].lower() for c in chans)


def _parse_motion_header(lines: list[str], i: int, where: str) -> tuple[int, float, int]:
    """``MOTION``, ``Frames:`` and ``Frame Time:`` from line ``i``: ``(n_frames, frame_time, next line)``."""
    i = _skip_blank(lines, i)
    if i >= len(lines) or lines[i].strip().upper() != "MOTION":
        raise _err(where, "expected 'MOTION' after the hierarchy", min(i, len(lines) - 1))
    i += 1
    n_frames = frame_time = None
    for _ in range(2):
        i = _skip_blank(lines, i)
        if i >= len(lines):
            break
        m = re.match(r"^\s*(Frames|Frame\s+Time)\s*:\s*(\S+)\s*$", lines[i], re.IGNORECASE)
        if not m:
            raise _err(where, f"expected 'Frames:' and 'Frame Time:', found {lines[i].strip()[:40]!r}", i)
        try:
            if m.group(1).lower() == "frames":
                n_frames = int(m.group(2))
            else:
                frame_time = float(m.group(2))
        except ValueError:
            raise _err(where, f"bad number {m.group(2)!r}", i) from None
        i += 1
    if n_frames is None or frame_time is None:
        raise _err(where, "missing 'Frames:' or 'Frame Time:'", min(i, len(lines) - 1))
    if not frame_time > 0:
        raise _err(where, f"Frame Time must be positive, found {frame_time}", i - 1)
    return n_frames, frame_time, i


def _parse_frames(lines: list[str], n_frames: int, n_channels: int, where: str) -> np.ndarray:
    """The channel values ``(n_frames, n_channels)`` of the frame lines, checked complete and finite."""
    C = n_channels
    try:
        flat = np.array("\n".join(lines).split(), dtype=float)
    except ValueError:
        rows = [r for r in lines if r.strip()]
        for k, r in enumerate(rows):
            try:
                [float(v) for v in r.split()]
            except ValueError:
                raise InputError(f"{where}: frame {k}: non-numeric channel value") from None
        raise
    if n_frames == 0 or flat.size != n_frames * C:
        rows = [r for r in lines if r.strip()]
        bad = next((k for k, r in enumerate(rows) if len(r.split()) != C), None)
        detail = f"; frame {bad} has {len(rows[bad].split())} values" if bad is not None else ""
        raise InputError(
            f"{where}: expected {n_frames} frames of {C} channel values, found {flat.size} values "
            f"in {len(rows)} rows{detail} (truncated file?)"
        )
    values = flat.reshape(n_frames, C)
    if not np.isfinite(values).all():
        bad = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise InputError(f"{where}: frame {bad}: non-finite channel value")
    return values


# ------------------------------------------------------------------------------------------
# The synthetic rest frame some converters put first (CMU, cgspeed's BVH conversion)
# ------------------------------------------------------------------------------------------


def has_synthetic_first_frame(motion: BvhMotion, jump_ratio: float = 8.0) -> bool:
    """Whether frame 0 is a synthetic rest pose (e.g. the T-pose of the CMU BVH conversion).

    A synthetic frame has *round* rotation values (every rotation channel an integer number of
    degrees, mostly zero) and the pose jumps from it to frame 1 far more than between any later
    neighbours: the largest joint displacement 0 -> 1 exceeds ``jump_ratio`` times the 99th
    percentile of the frame-to-frame displacements that follow. Real first frames fail one test.
    """
    if motion.num_frames < 3:
        return False
    sk = motion.skeleton
    start = sk.channel_start()
    rot_cols = [start[j] + k for j, ch in enumerate(sk.channels) for k, c in enumerate(ch) if c.endswith("rotation")]
    r0 = motion.values[0, rot_cols]
    if not (np.all(np.abs(r0 - np.round(r0)) < 1e-9) and np.mean(r0 == 0) >= 0.5):
        return False
    n = min(motion.num_frames, 241)
    _, P = motion.frames(slice(0, n)).world()
    step = np.linalg.norm(np.diff(P, axis=0), axis=-1).max(-1)  # (n-1,) largest joint move per step
    later = np.percentile(step[1:], 99)
    scale = np.linalg.norm(np.ptp(P[1], axis=0))  # body size, file units
    return bool(step[0] > jump_ratio * max(later, 1e-3 * scale))


# ------------------------------------------------------------------------------------------
# Writing
# ------------------------------------------------------------------------------------------


def write_bvh(
    path: str | os.PathLike,
    names: tuple[str, ...] | list[str],
    parents: tuple[int, ...] | list[int],
    offsets: np.ndarray,
    local_rotmats: np.ndarray,
    root_positions: np.ndarray,
    frame_time: float,
    *,
    end_sites: dict[int, np.ndarray] | None = None,
    order: str = "ZXY",
    precision: int = 6,
) -> Path:
    """Write a BVH file: the root with 6 channels, every other joint with 3 rotation channels.

    Args:
        names, parents: the skeleton (parents before children, root first).
        offsets (J, 3): rest offsets (the root's is its rest position).
        local_rotmats (T, J, 3, 3): local rotations (root: global).
        root_positions (T, 3): root position channels.
        frame_time: seconds per frame.
        end_sites: joint index -> End Site offset (3,); leaves without one get a zero offset.
        order: Euler channel order of every joint (intrinsic, ``R = R_a1 R_a2 R_a3``).
    The file is written atomically (a temporary file, then renamed).
    """
    path = Path(path)
    J = len(names)
    offsets = np.asarray(offsets, float)
    R = np.asarray(local_rotmats, float)
    pos = np.asarray(root_positions, float)
    if offsets.shape != (J, 3) or R.shape[1:] != (J, 3, 3) or pos.shape != (R.shape[0], 3) or parents[0] != -1:
        raise ValueError(f"write_bvh: inconsistent shapes offsets {offsets.shape}, rotations {R.shape}, root {pos.shape}")
    end_sites = dict(end_sites or {})
    children: dict[int, list[int]] = {j: [] for j in range(J)}
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    rot_ch = " ".join(f"{a}rotation" for a in order.upper())
    fmt = f"{{:.{precision}f}}"
    out: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(fmt.format(v) for v in offsets[j]))
        chans = f"6 Xposition Yposition Zposition {rot_ch}" if depth == 0 else f"3 {rot_ch}"
        out.append(f"{ind}\tCHANNELS {chans}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j] or j in end_sites:
            off = np.asarray(end_sites.get(j, np.zeros(3)), float)
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET " + " ".join(fmt.format(v) for v in off), f"{ind}\t}}"])
        out.append(f"{ind}}}")

    emit(0, 0)
    # channel columns follow the hierarchy order of emission (depth first), not the index order
    order_idx: list[int] = []

    def walk(j: int) -> None:
        order_idx.append(j)
        for c in children[j]:
            walk(c)

    walk(0)
    eul = rotmat_to_euler(R[:, order_idx], order)  # (T, J, 3)
    rows = np.concatenate([pos, eul.reshape(len(pos), -1)], axis=1)
    out += ["MOTION", f"Frames: {len(rows)}", f"Frame Time: {frame_time:.8f}"]
    body = "\n".join(" ".join(fmt.format(v) for v in row) for row in rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(out) + "\n" + body + "\n")
    os.replace(tmp, path)
    return path
