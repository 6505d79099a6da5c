"""VPoser v1.0 (Pavlakos et al. 2019, ``nghorbani/human_body_prior`` branch ``cvpr19``), exactly.

A VAE over the 21 body-joint rotations (axis-angle, 63 values):

* encoder: BN1d(63) -> FC 63->512 -> LeakyReLU(0.2) -> BN1d(512) -> Dropout(0.1) -> FC 512->512 ->
  LeakyReLU(0.2); heads ``mu`` 512->32 and ``logvar`` 512->32, the latter used through softplus
  as the standard deviation (the official code's naming, not a log-variance);
* decoder: FC 32->512 -> LeakyReLU -> Dropout -> FC 512->512 -> LeakyReLU -> FC 512->126 -> per joint,
  6 numbers read as a row-major 3x2 matrix whose two columns are Gram-Schmidt orthonormalised
  into the first two columns of the rotation (the third is their cross product).

SLAHMR uses it in eval mode: the encoder mean initialises the latent, the decoder maps the
latent back to a pose, and the prior energy is ``sum(z**2)``. The user's ``vposer_v1_0`` folder
(``*.ini`` settings and ``snapshots/*.pt``; the newest snapshot by modification time, as the
official loader does) is loaded strictly; nothing of it is shipped.
"""

from __future__ import annotations

import ast
import configparser
import logging
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .. import InputError
from ..body.skeleton import NUM_BODY_JOINTS
from ..geometry import rot6d_to_rotmat, rotmat_to_rotvec
from . import _io

log = logging.getLogger(__name__)


class VPoserV1(nn.Module):
    """VPoser v1.0 with the official module names (``bodyprior_enc_*``, ``bodyprior_dec_*``)."""

    def __init__(self, num_neurons: int = 512, latent_dim: int = 32, num_joints: int = NUM_BODY_JOINTS):
        super().__init__()
        n = 3 * num_joints
        self.num_joints, self.latent_dim = num_joints, latent_dim
        self.bodyprior_enc_bn1 = nn.BatchNorm1d(n)
        self.bodyprior_enc_fc1 = nn.Linear(n, num_neurons)
        self.bodyprior_enc_bn2 = nn.BatchNorm1d(num_neurons)
        self.bodyprior_enc_fc2 = nn.Linear(num_neurons, num_neurons)
        self.bodyprior_enc_mu = nn.Linear(num_neurons, latent_dim)
        self.bodyprior_enc_logvar = nn.Linear(num_neurons, latent_dim)
        self.dropout = nn.Dropout(p=0.1)
        self.bodyprior_dec_fc1 = nn.Linear(latent_dim, num_neurons)
        self.bodyprior_dec_fc2 = nn.Linear(num_neurons, num_neurons)
        self.bodyprior_dec_out = nn.Linear(num_neurons, 6 * num_joints)

    def encode(self, pose_body: Tensor) -> tuple[Tensor, Tensor]:
        """Posterior of a pose: (..., 21, 3) or (..., 63) axis-angle -> (mean, std), each (..., 32)."""
        lead = _pose_lead(pose_body, self.num_joints)
        x = pose_body.reshape(-1, 3 * self.num_joints)
        x = F.leaky_relu(self.bodyprior_enc_fc1(self.bodyprior_enc_bn1(x)), 0.2)
        x = self.dropout(self.bodyprior_enc_bn2(x))
        x = F.leaky_relu(self.bodyprior_enc_fc2(x), 0.2)
        mean, std = self.bodyprior_enc_mu(x), F.softplus(self.bodyprior_enc_logvar(x))
        return mean.reshape(*lead, -1), std.reshape(*lead, -1)

    def decode_rotmat(self, z: Tensor) -> Tensor:
        """Latent (..., 32) -> body-joint rotation matrices (..., 21, 3, 3)."""
        x = F.leaky_relu(self.bodyprior_dec_fc1(z), 0.2)
        x = F.leaky_relu(self.bodyprior_dec_fc2(self.dropout(x)), 0.2)
        x = self.bodyprior_dec_out(x)
        return vposer_6d_to_rotmat(x.reshape(*z.shape[:-1], self.num_joints, 6))

    def decode(self, z: Tensor) -> Tensor:
        """Latent (..., 32) -> body pose axis-angle (..., 21, 3)."""
        return rotmat_to_rotvec(self.decode_rotmat(z))


def _pose_lead(pose_body: Tensor, num_joints: int) -> torch.Size:
    """Leading shape of a pose given as (..., J, 3) or (..., 3J)."""
    if pose_body.shape[-1] == 3 * num_joints:
        return pose_body.shape[:-1]
    if pose_body.shape[-2:] == (num_joints, 3):
        return pose_body.shape[:-2]
    raise ValueError(f"expected a body pose (..., {num_joints}, 3) or (..., {3 * num_joints}); got {tuple(pose_body.shape)}")


def vposer_6d_to_rotmat(x: Tensor) -> Tensor:
    """VPoser's 6D layout (..., 6) = a row-major 3x2 matrix ``[[a1x, a2x], [a1y, a2y], [a1z, a2z]]``.

    Returns (..., 3, 3) with columns ``b1 = a1/|a1|``, ``b2`` = ``a2`` orthonormalised against
    ``b1``, ``b3 = b1 x b2``.
    """
    cols = x.reshape(*x.shape[:-1], 3, 2).transpose(-1, -2).reshape(*x.shape[:-1], 6)
    return rot6d_to_rotmat(cols)


# ---------------------------------------------------------------------------------------------
# the user's vposer_v1_0 folder


def read_vposer_settings(folder: str | Path) -> dict:
    """``num_neurons``, ``latentD`` and ``data_shape`` from the folder's ``*.ini`` (Configer format)."""
    folder = Path(folder)
    inis = sorted(folder.glob("*.ini"))
    if not inis:
        raise InputError(f"{folder}: no VPoser settings (*.ini) in the folder; expected the vposer_v1_0 folder")
    found: dict[str, dict] = {}
    for ini in inis:
        cp = configparser.ConfigParser(inline_comment_prefixes=("#",), strict=False, interpolation=None)
        try:
            cp.read(ini)
        except configparser.Error as e:
            raise InputError(f"{ini}: not a readable .ini ({e})") from None
        vals = {}
        for sec in cp.sections():
            for key in ("num_neurons", "latentd", "data_shape"):
                if cp.has_option(sec, key):
                    try:
                        vals[key] = ast.literal_eval(cp.get(sec, key).strip())
                    except (ValueError, SyntaxError):
                        raise InputError(f"{ini}: [{sec}] {key} = {cp.get(sec, key)!r} is not a literal") from None
        if vals:
            found[str(ini)] = vals
    complete = {k: v for k, v in found.items() if len(v) == 3}
    if not complete:
        raise InputError(f"{folder}: no *.ini names num_neurons, latentD and data_shape (read {[str(i) for i in inis]})")
    distinct = {tuple(sorted((k, str(x)) for k, x in v.items())) for v in complete.values()}
    if len(distinct) > 1:
        raise InputError(f"{folder}: the *.ini files disagree on the network settings: {complete}")
    v = next(iter(complete.values()))
    shape = list(v["data_shape"])
    if len(shape) != 3 or shape[0] != 1 or shape[2] != 3:
        raise InputError(f"{folder}: data_shape {shape} is not [1, J, 3]")
    return {"num_neurons": int(v["num_neurons"]), "latent_dim": int(v["latentd"]), "num_joints": int(shape[1])}


def newest_snapshot(folder: str | Path) -> Path:
    """The newest ``snapshots/*.pt`` by modification time (the official loader's choice)."""
    snaps = sorted(Path(folder, "snapshots").glob("*.pt"), key=lambda p: (p.stat().st_mtime, p.name))
    if not snaps:
        raise InputError(f"{folder}: no snapshots/*.pt in the VPoser folder")
    return snaps[-1]


def load_vposer(folder: str | Path, dtype: torch.dtype = torch.float32) -> VPoserV1:
    """Load a ``vposer_v1_0`` folder strictly; returns the model frozen in eval mode."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: VPoser folder not found")
    settings = read_vposer_settings(folder)
    if settings["num_joints"] != NUM_BODY_JOINTS:
        raise InputError(f"{folder}: VPoser for {settings['num_joints']} joints; the body pose has {NUM_BODY_JOINTS}")
    model = VPoserV1(**settings)
    snap = newest_snapshot(folder)
    state = _io.torch_load(snap)
    if isinstance(state, dict) and "model" in state and not any(k.startswith("bodyprior") for k in state):
        state = state["model"]
    if not isinstance(state, dict):
        raise InputError(f"{snap}: not a state dict")
    _io.load_state_strict(model, _io.strip_prefix(state), str(snap), "VPoser v1.0")
    log.info("loaded VPoser %s (%s)", snap, settings)
    return _io.freeze(model.to(dtype))
