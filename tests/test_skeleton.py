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
