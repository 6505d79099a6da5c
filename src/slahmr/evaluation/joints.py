"""The evaluation joint protocols: which 14 joints are compared, stated in every table.

* ``smpl22-eval14`` (default, any body model): the 14 joints of the 22 SMPL body joints that
  match the H36M-14 set (:data:`slahmr.body.skeleton.EVAL14_FROM_SMPL22`): ankles, knees, hips,
  wrists, elbows, shoulders, neck, head, in SPIN's J14 order.
* ``h36m14`` (SMPL/SMPL-H with a regressor file): the official protocol, rows
  ``[6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10]`` of ``J_regressor_h36m.npy`` (17 x 6890)
  applied to the mesh vertices (the pelvis row is not used). Same order as above.
"""

from __future__ import annotations

import numpy as np

from .. import InputError
from ..body.skeleton import EVAL14_FROM_SMPL22, NUM_JOINTS

H36M17_TO_J14: tuple[int, ...] = (6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10)

PROTOCOLS: dict[str, str] = {
    "smpl22-eval14": "14 joints taken from the 22 SMPL body joints (ankles, knees, hips, wrists, elbows, "
    "shoulders, neck, head); not the H36M regressor, so not numerically comparable with the paper",
    "h36m14": "14 H36M-regressor joints from the SMPL mesh (the official SLAHMR protocol)",
}


def resolve_protocol(joints: str, body_model: str, h36m_regressor: str | None) -> str:
    """The protocol named by the config's ``steps.evaluate.joints`` (``auto`` resolved).

    ``auto`` gives ``h36m14`` when the body model has the SMPL mesh (``smpl``/``smplh``) and a
    regressor file is configured, otherwise ``smpl22-eval14``. Asking for ``h36m14`` without
    both raises InputError.
    """
    mesh = body_model in ("smpl", "smplh")
    if joints == "auto":
        return "h36m14" if mesh and h36m_regressor else "smpl22-eval14"
    if joints == "h36m14" and not (mesh and h36m_regressor):
        raise InputError(
            f"joints protocol h36m14 needs an SMPL/SMPL-H body model and body.h36m_regressor "
            f"(got body model {body_model!r}, regressor {h36m_regressor!r})"
        )
    if joints not in PROTOCOLS:
        raise InputError(f"unknown joint protocol {joints!r}; known: {sorted(PROTOCOLS)} or 'auto'")
    return joints


def protocol_caption(protocol: str) -> str:
    """The sentence every table prints about its joints. Raises InputError for unknown names."""
    try:
        return f"Joints: {protocol} = {PROTOCOLS[protocol]}."
    except KeyError:
        raise InputError(f"unknown joint protocol {protocol!r}; known: {sorted(PROTOCOLS)}") from None


def eval14_from_smpl22(joints: np.ndarray) -> np.ndarray:
    """Select the 14 evaluation joints: (..., 22, 3) -> (..., 14, 3)."""
    joints = np.asarray(joints)
    if joints.shape[-2:] != (NUM_JOINTS, 3):
        raise InputError(f"expected (..., {NUM_JOINTS}, 3) SMPL joints, got shape {joints.shape}")
    return joints[..., list(EVAL14_FROM_SMPL22), :]


def h36m14_regressor(j_regressor_h36m: np.ndarray) -> np.ndarray:
    """The official (14, V) regressor from ``J_regressor_h36m.npy`` (17, V)."""
    reg = np.asarray(j_regressor_h36m)
    if reg.ndim != 2 or reg.shape[0] != 17:
        raise InputError(f"J_regressor_h36m must be (17, V), got shape {reg.shape}")
    return reg[list(H36M17_TO_J14)]


def regress_joints(regressor: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Joints from mesh vertices: (J, V) with (..., V, 3) -> (..., J, 3)."""
    return np.einsum("jv,...vd->...jd", regressor, vertices)
