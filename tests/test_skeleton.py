from slahmr.body import skeleton as sk


def test_tables_are_consistent():
    assert len(sk.SMPL_JOINTS) == len(sk.SMPL_PARENTS) == 22
    assert all(p < i for i, p in enumerate(sk.SMPL_PARENTS))  # parents come first
    for i, slot in enumerate(sk.COCO17_TO_OPENPOSE25):
        assert sk.COCO17[i] == sk.OPENPOSE25[slot]
    # the official mapping, slot by slot (reference §1.4)
    assert sk.COCO17_TO_OPENPOSE25 == (0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11)
    for i, j in enumerate(sk.COCO17_FLIP):
        a, b = sk.COCO17[i], sk.COCO17[j]
        assert a == b == "nose" or a.replace("left", "right") == b or a.replace("right", "left") == b
    assert [sk.SMPL_JOINTS[i] for i in sk.EVAL14_FROM_SMPL22] == [n.replace("head", "head") for n in sk.EVAL14_NAMES]
    assert sk.SMPL_JOINTS[sk.CONTACT_JOINTS[-1]] == "right_wrist"


def test_forward_kinematics_against_a_per_joint_loop():
    import torch

    from slahmr.body.kinematics import forward_kinematics, tree_levels
    from slahmr.geometry import rotvec_to_rotmat

    assert len(tree_levels(sk.SMPL_PARENTS)) == 8
    g = torch.Generator().manual_seed(0)
    # SMPL's order is already depth order (no permutation); the second tree is not (depths 0 1 2 1 2 3)
    for parents in (sk.SMPL_PARENTS, (-1, 0, 1, 0, 3, 2)):
        J = len(parents)
        R = rotvec_to_rotmat(0.5 * torch.randn(4, 3, J, 3, generator=g, dtype=torch.float64))
        rest = torch.randn(4, 1, J, 3, generator=g, dtype=torch.float64)
        G, P = forward_kinematics(R, rest, parents)
        for b in range(4):
            for t in range(3):
                Gr, Pr = [None] * J, [None] * J
                for j, p in enumerate(parents):
                    if p < 0:
                        Gr[j], Pr[j] = R[b, t, j], rest[b, 0, j]
                    else:
                        Gr[j] = Gr[p] @ R[b, t, j]
                        Pr[j] = Pr[p] + Gr[p] @ (rest[b, 0, j] - rest[b, 0, p])
                assert torch.allclose(torch.stack(Pr), P[b, t], atol=1e-12)
                assert torch.allclose(torch.stack(Gr), G[b, t], atol=1e-12)
        # exact gradients (the permutation and the level splits have their own backward)
        Rq = R[:1, :1].clone().requires_grad_()
        rq = rest[:1].clone().requires_grad_()
        assert torch.autograd.gradcheck(lambda a, c, parents=parents: forward_kinematics(a, c, parents), (Rq, rq))
    parents = sk.SMPL_PARENTS
    R = rotvec_to_rotmat(0.5 * torch.randn(4, 3, 22, 3, generator=g, dtype=torch.float64))
    rest = torch.randn(4, 1, 22, 3, generator=g, dtype=torch.float64)
    # identity rotations reproduce the rest pose; gradients flow to rotations and rest joints
    I = torch.eye(3, dtype=torch.float64).expand(22, 3, 3)
    assert torch.allclose(forward_kinematics(I, rest[0, 0], parents)[1], rest[0, 0])
    r = rest.clone().requires_grad_()
    forward_kinematics(R, r, parents)[1].sum().backward()
    assert torch.isfinite(r.grad).all()
