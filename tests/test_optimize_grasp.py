"""The pose optimiser on the real hand: stage 1 exactness, recovery of a known stable grasp from its
labelled maps, loss decrease, joint limits and determinism."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from forcegrasp.model.optimize import OptimConfig, optimize_grasp
from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.optimizer import (
    Prune,
    build_targets,
    pose_argument,
    stage1_registration,
)
from forcegrasp.model.optimize.registration import axis_angle_to_matrix

DATA = Path(__file__).parent / "data" / "optimize_known_grasp.json"
SMALL = OptimConfig(stage2_steps=40, stage3_steps=25)


@pytest.fixture(scope="module")
def known(layer, cube):
    """The stored stable grasp, its hand, and its MuJoCo force label spread into maps."""
    from forcegrasp.model.contact import contact_maps
    from forcegrasp.model.labelling import label_grasp

    d = json.loads(DATA.read_text())
    hand = layer(
        global_orient=torch.tensor([d["global_orient"]]),
        hand_pose=torch.tensor([d["hand_pose"]]),
        betas=torch.tensor([d["betas"]]),
        transl=torch.tensor([d["transl"]]),
    )
    label = label_grasp(hand, cube, layer=layer)
    maps = contact_maps(hand, cube, contacts=label.contacts)
    return SimpleNamespace(hand=hand, label=label, maps=maps)


def test_stage1_registration_is_exact_on_mean_pose_part_centres(layer):
    rng = np.random.default_rng(0)
    rot = axis_angle_to_matrix(torch.tensor(rng.normal(size=(1, 3)), dtype=torch.float64))[0]
    shift = torch.tensor(rng.normal(size=3) * 0.1, dtype=torch.float64)
    parts = np.array([0, 6, 15])
    centres = layer.part_centres.double()[parts]
    targets = (centres @ rot.T + shift).numpy()
    kp = SimpleNamespace(parts=parts, targets=targets, forces=np.array([2.0, 1.0, 0.5]))
    maps = (np.zeros(4), np.zeros(4, dtype=np.int64), np.zeros(4))
    obj = SimpleNamespace(points=np.zeros((4, 3), np.float32), normals=np.zeros((4, 3), np.float32))
    t, _ = build_targets(obj, maps, kp, 1)  # type: ignore[arg-type]
    go, tr = stage1_registration(layer, t)
    out = layer(global_orient=go, hand_pose=pose_argument(layer, layer.mean_pose[None]), transl=tr)
    got = L.part_centres_from_joints(out.joints)[0, parts].double()
    assert torch.allclose(got, torch.tensor(targets), atol=2e-6)
    # Our part centres are the layer's own definition.
    rest = layer(hand_pose=pose_argument(layer, layer.mean_pose[None]))
    assert torch.allclose(L.part_centres_from_joints(rest.joints)[0], layer.part_centres, atol=1e-6)


def test_known_stable_grasp_is_recovered_from_its_labelled_maps(layer, cube, known):
    from forcegrasp.model.evaluate.displacement import simulation_displacement
    from forcegrasp.model.evaluate.penetration import penetration_depth

    # The fixture really is a stable grasp, and its label has forces.
    assert known.label.stable and known.maps.force.sum() > 1.0
    assert simulation_displacement(known.hand, cube)[0].displacement_cm < 2.0
    res = optimize_grasp(cube, known.maps, None, layer=layer, batch_size=1, seed=0)
    disp = simulation_displacement(res.hand, cube)[0]
    assert disp.ok and disp.displacement_cm < 2.0
    assert penetration_depth(res.hand, cube)[0] < 5.0
    # It is a grasp of the object, not a copy of the input: it started from the keypoints only.
    assert len(res.keypoints[0].parts) == 3


def test_loss_decreases_limits_hold_and_result_is_deterministic(layer, cube, known):
    a = optimize_grasp(cube, known.maps, None, layer=layer, batch_size=3, seed=7, config=SMALL)
    h2, h3 = a.history["stage2"], a.history["stage3"]
    assert h2[-1] < 0.5 * h2[0]
    assert h3[-1] < h3[0]
    lo, hi = layer.pose_lower, layer.pose_upper
    assert bool(((a.hand_pose >= lo - 1e-6) & (a.hand_pose <= hi + 1e-6)).all())
    # Elements 1 and 2 start from perturbed copies of the closed-form pose; element 0 does not.
    assert not torch.allclose(a.init["global_orient"][0], a.init["global_orient"][1])
    b = optimize_grasp(cube, known.maps, None, layer=layer, batch_size=3, seed=7, config=SMALL)
    for k in ("global_orient", "hand_pose", "betas", "transl"):
        assert torch.equal(getattr(a, k), getattr(b, k)), k
    assert set(a.losses) >= {
        "kp",
        "contact",
        "pene_sdf",
        "pene_inside",
        "self_pene",
        "reg",
        "total",
    }
    assert all(v.shape == (3,) for v in a.losses.values())


def test_joint_limits_hold_even_when_targets_ask_for_more(layer, cube):
    # Keypoint targets far inside the palm side pull the fingers past their range.
    parts = np.array([3, 6, 15])
    tgt = np.array([[0.0, 0.0, -0.2], [0.0, 0.0, -0.2], [0.0, 0.0, 0.2]])
    kp = SimpleNamespace(parts=parts, targets=tgt, forces=np.ones(3))
    n = cube.points.shape[0]
    maps = (np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n))
    res = optimize_grasp(cube, maps, kp, layer=layer, batch_size=1, config=SMALL)
    lo, hi = layer.pose_lower, layer.pose_upper
    assert bool(((res.hand_pose >= lo - 1e-6) & (res.hand_pose <= hi + 1e-6)).all())


def test_bad_inputs_are_refused(layer, cube):
    n = cube.points.shape[0]
    with pytest.raises(ValueError, match="map has"):
        optimize_grasp(cube, (np.zeros(3), np.zeros(3), np.zeros(3)), None, layer=layer)
    kp = SimpleNamespace(parts=np.array([17]), targets=np.zeros((1, 3)), forces=np.ones(1))
    with pytest.raises(ValueError, match="parts"):
        optimize_grasp(cube, (np.zeros(n), np.zeros(n), np.zeros(n)), kp, layer=layer)
    with pytest.raises(ValueError, match="batch_size"):
        optimize_grasp(
            cube, (np.zeros(n), np.zeros(n), np.zeros(n)), None, layer=layer, batch_size=0
        )


def test_early_stop_ends_a_converged_stage(layer, cube, known):
    cfg = OptimConfig(
        stage2_steps=200, stage3_steps=5, early_stop_rel=0.05, early_stop_window=5, min_steps=10
    )
    res = optimize_grasp(cube, known.maps, None, layer=layer, batch_size=1, config=cfg)
    assert 10 <= res.steps["stage2"] < 200
    assert len(res.history["stage2"]) == res.steps["stage2"]


@pytest.mark.parametrize("margin_m", [0.0, 0.002])
def test_penetration_sdf_matches_the_full_query_in_value_and_gradient(cube, margin_m):
    """``sdf_for_penetration`` queries the grid with gradient only at deep vertices; the values and
    the penetration term's gradient must be exactly those of ``obj.sdf`` at every vertex."""
    g = torch.Generator().manual_seed(3)
    pts = (torch.rand(4, 300, 3, generator=g) - 0.5) * 0.09  # a 9 cm box around the 6 cm cube
    pts[2] += 0.2  # one grasp wholly outside: no deep vertex
    full = pts.clone().requires_grad_(True)
    part = pts.clone().requires_grad_(True)
    ref = cube.sdf(full)
    got = L.sdf_for_penetration(cube, part, margin_m)
    assert torch.equal(got.detach(), ref.detach())
    assert bool((ref < -margin_m).any()) and not bool((ref[2] < -margin_m).any())
    L.sdf_penetration(ref, margin_m).sum().backward()
    L.sdf_penetration(got, margin_m).sum().backward()
    assert full.grad is not None and part.grad is not None
    assert torch.equal(part.grad, full.grad) and float(full.grad.abs().sum()) > 0
    plain = L.sdf_for_penetration(cube, pts, margin_m)  # no gradient asked: the plain query
    assert torch.equal(plain, ref.detach())


@pytest.mark.parametrize("after", [9, 40])
def test_pruning_keeps_rows_that_go_on_as_in_the_whole_batch(layer, cube, known, after) -> None:
    """``Prune``: partway through stage 3 (or at its end, when it ends sooner) the chooser sees the
    whole batch and names the rows to keep; those finish as they would have in the whole batch
    (every term is per grasp and Adam's moments go with them; to float32 rounding: 1.5e-8 of
    2e-8 relative here), in the chooser's order."""
    cfg = OptimConfig(stage2_steps=15, stage3_steps=25, min_steps=100)  # no early stop
    full = optimize_grasp(cube, known.maps, None, layer=layer, batch_size=4, seed=3, config=cfg)
    seen: list[int] = []

    def choose(hand) -> list[int]:
        seen.append(hand.vertices.shape[0])
        assert not hand.vertices.requires_grad
        return [2, 0]

    pruned = optimize_grasp(
        cube, known.maps, None, layer=layer, batch_size=4, seed=3, config=cfg,
        prune=Prune(after, choose),
    )  # fmt: skip
    assert seen == [4]
    want = full.take([2, 0])
    for k in ("global_orient", "hand_pose", "betas", "transl"):
        torch.testing.assert_close(getattr(pruned, k), getattr(want, k), rtol=0, atol=1e-6)
    torch.testing.assert_close(pruned.hand.vertices, want.hand.vertices, rtol=0, atol=1e-6)
    assert pruned.steps["stage3"] == 25 and len(pruned.keypoints) == 2
    np.testing.assert_allclose(pruned.losses["total"], want.losses["total"], rtol=1e-5)
    torch.testing.assert_close(pruned.init["transl"], want.init["transl"], rtol=0, atol=0)
