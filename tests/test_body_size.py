"""Body-size metrics: the WA similarity's scale, rest-mesh stature, per-person height errors."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from slahmr import InputError
from slahmr.evaluation.body_size import (
    height_errors,
    majority_person,
    rest_stature,
    stature,
    wa_similarity_scale,
)
from slahmr.evaluation.metrics import wa_mpjpe


def test_wa_similarity_scale_is_the_alignment_scale():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(40, 14, 3)) + np.array([0.0, 0.0, 5.0])
    R = Rotation.from_rotvec([0.2, -0.4, 1.0]).as_matrix()
    pred = (gt - 1.0) @ R.T / 1.24 + np.array([3.0, -2.0, 0.5])  # people 1.24x too small
    assert wa_similarity_scale(pred, gt) == pytest.approx(1.24, rel=1e-9)
    assert wa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-9)  # the same alignment
    assert np.isnan(wa_similarity_scale(np.zeros((0, 14, 3)), np.zeros((0, 14, 3))))


class _Box(torch.nn.Module):
    """A body whose rest mesh is two points 1 + shape[0] apart along y (the model's up axis)."""

    name = "box"

    def __init__(self, vertices: bool = True):
        super().__init__()
        self.register_buffer("w", torch.zeros(1, dtype=torch.float64))
        self.vertices = vertices

    def forward(self, root, pose, trans, shape, keypoints=False, vertices=True):
        top = torch.stack([0.3 * shape[..., 1], 1.0 + shape[..., 0], shape[..., 1]], -1)  # (B,3)
        v = torch.stack([torch.zeros_like(top), top], -2)  # (B,2,3)
        return SimpleNamespace(vertices=v if self.vertices else None)


def test_rest_stature_is_the_rest_mesh_height_for_every_shape():
    shapes = np.array([[[0.0, 0.0], [0.5, 2.0], [-0.2, 1.0]]])  # (1, 3, S)
    np.testing.assert_allclose(rest_stature(_Box(), shapes), [[1.0, 1.5, 0.8]])
    with pytest.raises(InputError, match="no vertices"):
        rest_stature(_Box(vertices=False), [0.0, 0.0])


def test_stature_has_gradients():
    shape = torch.tensor([[0.5, 2.0]], dtype=torch.float64, requires_grad=True)
    h = stature(_Box(), shape)
    h.sum().backward()
    np.testing.assert_allclose(h.detach().numpy(), [1.5])
    np.testing.assert_allclose(shape.grad.numpy(), [[1.0, 0.0]])


def test_rest_stature_of_the_open_body_model():
    from slahmr.synth.demo import generator_body

    body = generator_body()
    h = rest_stature(body, body.mean_shape().numpy())
    assert 1.6 < float(h) < 1.8  # anny's mean adult


def test_height_errors_follow_the_majority_match():
    match = np.array([[0, 0, 1, -1], [-1, 1, 1, 1], [-1, -1, -1, -1]])
    assert majority_person(match).tolist() == [0, 1, -1]
    err = height_errors([1.70, 1.60, 1.80], [1.75, 1.62], match)
    np.testing.assert_allclose(err[:2], [-0.05, -0.02])
    assert np.isnan(err[2])
    with pytest.raises(ValueError, match="statures"):
        height_errors([1.7], [1.7], match)
