"""Left-right mirroring of training clips (priors.data.mirror_clip) against the body model."""

import numpy as np
import pytest
import torch

from slahmr.body import load_body_model
from slahmr.body.skeleton import CONTACT_JOINTS, SMPL_JOINTS
from slahmr.geometry import rotmat_to_rotvec
from slahmr.priors.data import MIRROR_SUFFIX, Clip, mirror_clip
from slahmr.priors.state import build_states

F64 = torch.float64


@pytest.fixture(scope="module")
def body():
    return load_body_model({"backend": "anny", "dtype": "float64"})


def make_clip(body, T=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    shape = 0.5 * torch.randn(body.num_shape, generator=g, dtype=F64)
    root = 0.6 * torch.randn(T, 3, generator=g, dtype=F64)
    pose = 0.3 * torch.randn(T, 21, 3, generator=g, dtype=F64)
    trans = torch.randn(T, 3, generator=g, dtype=F64)
    joints = body.joints(root, pose, trans, shape)
    contacts = (torch.rand(T, len(CONTACT_JOINTS), generator=g) > 0.5).to(F64)
    return Clip(
        name="c", source_set="s", store="x.h5", licence="L", content="walk", style="normal",
        states=build_states(trans, root, pose, joints, fps=30.0), contacts=contacts,
        rest_joints=body.rest_joints(shape), pose_body=pose.numpy(), extra={"shape": shape.numpy()},
    ), shape  # fmt: skip


def test_mirrored_clip_is_what_the_body_model_gives_for_the_mirrored_parameters(body):
    clip, shape = make_clip(body)
    m = mirror_clip(clip, 30.0)
    st = m.states
    assert m.name == "c" + MIRROR_SUFFIX and m.extra["mirror_of"] == "c"
    # the reflected parameters, through the body model, give the reflected joints
    root, pose = rotmat_to_rotvec(st.root_orient), rotmat_to_rotvec(st.pose_body)
    assert torch.allclose(body.joints(root, pose, st.trans, shape), st.joints, atol=1e-6)
    assert np.allclose(m.pose_body, pose.numpy(), atol=1e-8)  # axis-angle copy consistent with the matrices
    # joints: left and right exchanged, x negated
    li, ri = SMPL_JOINTS.index("left_wrist"), SMPL_JOINTS.index("right_wrist")
    assert torch.allclose(st.joints[:, li], clip.states.joints[:, ri] * torch.tensor([-1.0, 1.0, 1.0], dtype=F64))
    la, ra = CONTACT_JOINTS.index(SMPL_JOINTS.index("left_ankle")), CONTACT_JOINTS.index(SMPL_JOINTS.index("right_ankle"))
    assert torch.equal(m.contacts[:, la], clip.contacts[:, ra])
    # reflected velocities: x negated for the translation; twice reflected is the original
    assert torch.allclose(st.trans_vel, clip.states.trans_vel * torch.tensor([-1.0, 1.0, 1.0], dtype=F64), atol=1e-9)
    back = mirror_clip(m, 30.0)
    for a, b in zip(back.states, clip.states):
        assert torch.allclose(a, b, atol=1e-9)
    assert torch.equal(back.contacts, clip.contacts)
