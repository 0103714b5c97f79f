"""``scene.convex_hull_mesh``: the hand parts' and object pieces' hulls of the MuJoCo scenes, the
same meshes as ``trimesh.convex.convex_hull`` without its repair pass."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from forcegrasp.model.hand import HandLayer
from forcegrasp.model.labelling.scene import convex_hull_mesh, hand_part_hulls, usable_pieces


def _same_as_trimesh(points: np.ndarray) -> None:
    ref = trimesh.convex.convex_hull(points)
    mesh = convex_hull_mesh(points)
    assert mesh is not None
    np.testing.assert_array_equal(mesh.vertices, ref.vertices)
    np.testing.assert_array_equal(mesh.faces, ref.faces)
    assert mesh.is_winding_consistent and mesh.volume > 0  # outward: a positive signed volume
    # the volume floor reads the hull's volume to within 1e-9 of trimesh's
    volume = abs(float(ref.volume))
    assert convex_hull_mesh(points, min_volume=volume * (1 - 1e-9)) is not None
    assert convex_hull_mesh(points, min_volume=volume * (1 + 1e-9)) is None


def test_matches_trimesh_on_random_clouds_of_every_scale() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        n = int(rng.integers(5, 80))
        scale = float(rng.uniform(1e-3, 0.2))
        _same_as_trimesh(rng.normal(size=(n, 3)) * scale * rng.uniform(0.2, 1.0, size=3))


def test_matches_trimesh_on_the_parts_of_posed_hands() -> None:
    layer = HandLayer.default()
    g = torch.Generator().manual_seed(1)
    out = layer(
        global_orient=torch.randn(3, 3, generator=g),
        hand_pose=0.6 * torch.randn(3, 45, generator=g),
        transl=0.1 * torch.randn(3, 3, generator=g),
    )
    parts = layer.parts.numpy()
    for b in range(3):
        v = out.vertices[b].detach().double().numpy()
        for k in range(16):
            _same_as_trimesh(v[parts == k])


def test_flat_and_collinear_points_give_none_and_are_skipped() -> None:
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.2, 0]], dtype=float)
    line = np.outer(np.linspace(0, 1, 6), [1.0, 2.0, 3.0])
    assert convex_hull_mesh(flat) is None
    assert convex_hull_mesh(line) is None
    box = trimesh.creation.box(extents=(0.01, 0.02, 0.03))
    pieces = usable_pieces([trimesh.Trimesh(flat, [[0, 1, 2]], process=False), box])
    assert len(pieces) == 1 and abs(pieces[0].volume - 6e-6) < 1e-12


def test_hand_part_hulls_skips_a_part_too_flat_for_the_volume_floor() -> None:
    layer = HandLayer.default()
    hand = layer().mesh(0)
    v = hand.vertices
    v[hand.parts == 5, 2] = v[hand.parts == 5, 2].mean()  # part 5 squashed into a plane
    hulls, skipped = hand_part_hulls(hand)
    assert 5 in skipped and 5 not in hulls
    assert len(hulls) == 15 and all(h.volume > 0 for h in hulls.values())
