"""The half-turned stage-1 starts (``OptimConfig.stage1_flips``): geometry of the flips, the choice
among starts, and that the option off leaves the optimiser as it was."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch

from forcegrasp.model.optimize import OptimConfig, optimize_grasp
from forcegrasp.model.optimize.optimizer import (
    best_start,
    build_targets,
    flipped_starts,
    pose_argument,
    repeat_targets,
    run_stage2,
    stage1_registration,
)
from forcegrasp.model.optimize.registration import (
    axis_angle_to_matrix,
    flipped_registrations,
    weighted_kabsch,
)

SMALL = OptimConfig(stage2_steps=30, stage3_steps=10)


def test_half_turns_put_an_off_plane_point_on_the_other_side_of_the_targets():
    g = torch.Generator().manual_seed(3)
    src = torch.randn(2, 3, 3, generator=g, dtype=torch.float64) * 0.05
    rot_true = axis_angle_to_matrix(torch.randn(2, 3, generator=g, dtype=torch.float64))
    dst = src @ rot_true.transpose(1, 2) + torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64)
    w = torch.tensor([[1.0, 2.0, 0.5], [1.0, 1.0, 1.0]], dtype=torch.float64)
    rot, t = weighted_kabsch(src, dst, w)
    rots, ts = flipped_registrations(rot, t, src, dst, w)
    assert rots.shape == (2, 3, 3, 3) and ts.shape == (2, 3, 3)
    assert torch.allclose(rots[:, 0], rot) and torch.allclose(ts[:, 0], t)
    eye = torch.eye(3, dtype=torch.float64).expand(2, 3, 3)
    wn = (w / w.sum(1, keepdim=True))[..., None]
    mu_s, mu_d = (wn * src).sum(1), (wn * dst).sum(1)
    # A point on the source's side of its triangle, off the plane.
    n_src = torch.linalg.cross(src[:, 1] - src[:, 0], src[:, 2] - src[:, 0])
    n_src = n_src / n_src.norm(dim=-1, keepdim=True)
    body = mu_s + 0.04 * n_src
    n_dst = (rot @ n_src.unsqueeze(-1)).squeeze(-1)
    for c in range(3):
        r = rots[:, c]
        assert torch.allclose(r.transpose(1, 2) @ r, eye, atol=1e-10)
        assert torch.allclose(torch.linalg.det(r), torch.ones(2, dtype=torch.float64))
        # The weighted centroid still lands on the targets' centroid.
        assert torch.allclose((r @ mu_s.unsqueeze(-1)).squeeze(-1) + ts[:, c], mu_d, atol=1e-10)
        moved = (r @ body.unsqueeze(-1)).squeeze(-1) + ts[:, c]
        side = ((moved - mu_d) * n_dst).sum(-1)
        expected = 0.04 if c == 0 else -0.04
        assert torch.allclose(side, torch.full((2,), expected, dtype=torch.float64), atol=1e-9)


def _targets_on_top_face(layer, cube):
    """Three keypoints 5 mm above the cube's top face, on the thumb, index and middle tips."""
    parts = np.array([15, 3, 6])
    targets = np.array([[-0.02, 0.0, 0.035], [0.02, 0.015, 0.035], [0.02, -0.015, 0.035]])
    kp = SimpleNamespace(parts=parts, targets=targets, forces=np.array([1.0, 1.0, 1.0]))
    n = int(cube.points.shape[0])
    maps = (np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n))
    t, _ = build_targets(cube, maps, kp, 1)
    return t, maps, kp


def test_the_start_of_least_keypoint_and_penetration_loss_is_kept(layer, cube):
    t, _, _ = _targets_on_top_face(layer, cube)
    go0, tr0 = stage1_registration(layer, t)
    go_s, tr_s = flipped_starts(layer, t, go0, tr0)
    assert go_s.shape == (3, 3) and torch.allclose(go_s[0], go0[0], atol=1e-5)
    t3 = repeat_targets(t, 3)
    lo = torch.as_tensor(layer.pose_lower, dtype=torch.float32)
    hi = torch.as_tensor(layer.pose_upper, dtype=torch.float32)
    pose = torch.as_tensor(layer.mean_pose, dtype=torch.float32).expand(3, -1).clamp(lo, hi)
    go, tr, pose2, hist = run_stage2(cube, layer, t3, go_s, tr_s, pose, SMALL, (lo, hi))
    assert len(hist) == SMALL.stage2_steps
    # Push start 0 through the cube: its penetration must lose it the choice.
    tr_deep = tr.clone()
    tr_deep[0] = tr[0] - torch.tensor([0.0, 0.0, 0.05])
    with torch.no_grad():
        depth = [
            torch.relu(
                -cube.sdf(
                    layer(
                        global_orient=go[c : c + 1],
                        hand_pose=pose_argument(layer, pose2[c : c + 1]),
                        transl=trs,
                    ).vertices
                )
            ).sum()
            for c, trs in ((0, tr_deep[0:1]), (0, tr[0:1]))
        ]
    assert depth[0] > depth[1] + 0.1
    best = best_start(cube, layer, t3, go, tr_deep, pose2, SMALL, 3)
    assert best.shape == (1,) and int(best[0]) != 0


def test_flips_off_is_the_paper_optimiser_and_on_is_deterministic(layer, cube):
    _, maps, kp = _targets_on_top_face(layer, cube)
    plain = optimize_grasp(cube, maps, kp, layer=layer, batch_size=2, seed=0, config=SMALL)
    again = optimize_grasp(
        cube, maps, kp, layer=layer, batch_size=2, seed=0, config=SMALL.with_(stage1_flips=False)
    )
    assert torch.equal(plain.transl, again.transl)
    flips = SMALL.with_(stage1_flips=True)
    a = optimize_grasp(cube, maps, kp, layer=layer, batch_size=2, seed=0, config=flips)
    b = optimize_grasp(cube, maps, kp, layer=layer, batch_size=2, seed=0, config=flips)
    assert torch.equal(a.transl, b.transl) and torch.equal(a.hand_pose, b.hand_pose)
    assert a.transl.shape == (2, 3) and a.init["transl"].shape == (2, 3)
    assert np.isfinite(a.losses["total"]).all()


def test_stage2_penetration_term_keeps_the_hand_out_of_the_object(layer, cube):
    """Keypoint-only stage 2 from the half-turned starts drives the hand through the cube; with the
    SDF half of L_pene in stage 2 the same starts end far less deep."""
    t, _, _ = _targets_on_top_face(layer, cube)
    go0, tr0 = stage1_registration(layer, t)
    go_s, tr_s = flipped_starts(layer, t, go0, tr0)
    t3 = repeat_targets(t, 3)
    lo = torch.as_tensor(layer.pose_lower, dtype=torch.float32)
    hi = torch.as_tensor(layer.pose_upper, dtype=torch.float32)
    pose = torch.as_tensor(layer.mean_pose, dtype=torch.float32).expand(3, -1).clamp(lo, hi)
    pene = []
    for w in (0.0, 0.5):
        cfg = OptimConfig(stage2_steps=60, stage2_w_pene=w)
        go, tr, p, _ = run_stage2(cube, layer, t3, go_s, tr_s, pose, cfg, (lo, hi))
        with torch.no_grad():
            out = layer(global_orient=go, hand_pose=pose_argument(layer, p), transl=tr)
            pene.append(torch.relu(-cube.sdf(out.vertices)).sum(-1))
    assert float(pene[0].max()) > 1.0  # metres summed over vertices: deep without the term
    assert bool((pene[1] < 0.5 * pene[0]).all())
