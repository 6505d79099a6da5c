"""Motion capture: BVH and AMASS import, retargeting to the body model, the clip store.

* :mod:`.bvh`: BVH reader (any channel order, position channels on any joint, End Sites),
  vectorised forward kinematics, writer; the synthetic first frame of converted CMU files.
* :mod:`.amass`: AMASS ``.npz`` (SMPL-H parameters).
* :mod:`.sources`: the Bandai-Namco and CMU joint maps, units, licences, labels.
* :mod:`.resample`: slerp of local rotations + linear translations.
* :mod:`.ik`: shape fit to bone lengths, closed-form initialisation, batched Gauss-Newton IK.
* :mod:`.retarget`: targets, spine placement, floor, contacts, errors for one clip.
* :mod:`.store`: the clip store (HDF5, schema ``mocap``); :mod:`.importer` files -> store.
* :mod:`.export`: body-model motion -> BVH (Blender); :mod:`.plot`: a frame's visual check.
"""
