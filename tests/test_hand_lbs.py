"""Pieces of the hand layer on crafted inputs with known answers: rotations, LBS, sealing, limits."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.model.hand import HandLayer
from forcegrasp.model.hand import limits as hand_limits
from forcegrasp.model.hand.lbs import forward_kinematics, skin
from forcegrasp.model.hand.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from forcegrasp.model.hand.topology import boundary_loops, seal_faces


def test_rodrigues_known_rotation_and_round_trip() -> None:
    R = axis_angle_to_matrix(torch.tensor([0.0, 0.0, math.pi / 2]))
    assert torch.allclose(
        R @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0]), atol=1e-6
    )
    g = torch.Generator().manual_seed(0)
    axis = torch.nn.functional.normalize(
        torch.randn(500, 3, generator=g, dtype=torch.float64), dim=1
    )
    angle = torch.rand(500, 1, generator=g, dtype=torch.float64) * (math.pi - 1e-3)
    r = axis * angle
    assert torch.allclose(matrix_to_axis_angle(axis_angle_to_matrix(r)), r, atol=1e-9)
    # near pi the axis comes back up to sign: compare the rotations
    near_pi = axis * (math.pi - 1e-7)
    again = axis_angle_to_matrix(matrix_to_axis_angle(axis_angle_to_matrix(near_pi)))
    assert torch.allclose(again, axis_angle_to_matrix(near_pi), atol=1e-6)


def test_forward_kinematics_of_a_two_bone_finger() -> None:
    # A chain root (0,0,0) -> joint 1 at (1,0,0) -> joint 2 at (2,0,0); bend joint 1 by 90 deg about z.
    parents = (-1, 0, 1)
    joints = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]])
    rot = torch.eye(3).repeat(1, 3, 1, 1)
    rot[0, 1] = axis_angle_to_matrix(torch.tensor([0.0, 0.0, math.pi / 2]))
    posed, rot_world, skin_trans = forward_kinematics(rot, joints, parents)
    assert torch.allclose(posed[0, 2], torch.tensor([1.0, 1.0, 0.0]), atol=1e-6)
    # a vertex at the finger tip fully on joint 2, one half way between joints 0 and 1 on the root
    verts = torch.tensor([[[3.0, 0, 0], [0.5, 0, 0]]])
    weights = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    out = skin(verts, weights, rot_world, skin_trans)
    assert torch.allclose(out[0], torch.tensor([[1.0, 2.0, 0.0], [0.5, 0.0, 0.0]]), atol=1e-6)
    # half-and-half weights blend the two transforms linearly (LBS, not DQS)
    mid = skin(
        torch.tensor([[[2.0, 0, 0]]]), torch.tensor([[0.0, 0.5, 0.5]]), rot_world, skin_trans
    )
    assert torch.allclose(mid[0, 0], torch.tensor([1.0, 1.0, 0.0]), atol=1e-6)


def test_sealing_closes_an_open_box() -> None:
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    top = np.flatnonzero(box.face_normals[:, 2] > 0.9)
    opened = np.delete(box.faces, top, axis=0)
    loops = boundary_loops(opened)
    assert len(loops) == 1 and len(loops[0]) == 4
    sealed = trimesh.Trimesh(box.vertices, seal_faces(opened), process=False)
    assert sealed.is_watertight and sealed.is_winding_consistent
    assert sealed.volume == pytest.approx(6.0)
    # a cylinder opening with many vertices: the zig-zag cap keeps the volume exact for a planar loop
    cyl = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=24)
    cap = np.flatnonzero(cyl.face_normals[:, 2] > 0.9)
    sealed = trimesh.Trimesh(
        cyl.vertices, seal_faces(np.delete(cyl.faces, cap, axis=0)), process=False
    )
    assert sealed.is_watertight and sealed.volume == pytest.approx(cyl.volume, rel=1e-9)


def test_component_bounds_contain_every_rotation_of_the_box() -> None:
    rng = np.random.default_rng(0)
    frames = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(16)])
    lo_l, hi_l = hand_limits.local_limits()
    lo, hi = hand_limits.component_bounds(frames, lo_l, hi_l)
    samples = lo_l[None] + (hi_l - lo_l)[None] * rng.random((2000, 16, 3))
    comps = np.einsum("jik,njk->nji", frames, samples)[:, 1:].reshape(2000, -1)
    assert (comps >= lo - 1e-12).all() and (comps <= hi + 1e-12).all()
    # and they are tight: every bound is reached exactly by one of the box's 8 corners
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))  # (8, 3)
    at_corners = lo_l[None] + (hi_l - lo_l)[None] * corners[:, None, :]  # (8, 16, 3)
    cc = np.einsum("jik,njk->nji", frames, at_corners)[:, 1:].reshape(8, -1)
    np.testing.assert_allclose(cc.min(0), lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cc.max(0), hi, rtol=0, atol=1e-12)


def test_estimated_frames_agree_with_the_exported_anny_frames() -> None:
    layer = HandLayer.default(dtype=torch.float64)
    k = layer().joints[0].numpy()
    est = hand_limits.estimate_frames(k)
    exported = layer.joint_frames.numpy()
    for j in range(1, 13):  # the four fingers; the thumb's saddle joint is not a hinge
        cos = float(est[j][:, 0] @ exported[j][:, 0])
        assert cos > math.cos(math.radians(30)), (j, cos)
