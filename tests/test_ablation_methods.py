"""The force ablations ``no-force`` and ``avg-force``: force-free keypoints, mean-force maps, the
methods and their registration (small in-code checkpoints)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR

from forcegrasp.model.ablations import (
    avg_force_grasps,
    no_force_grasps,
    with_mean_force,
)
from forcegrasp.model.force_aware import SampledMaps, sample_maps
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.train import save_checkpoint
from forcegrasp.model.keypoints_no_force import select_keypoints_without_forces
from forcegrasp.model.methods import registry
from forcegrasp.model.methods.ablations import AvgForceMethod, NoForceMethod
from forcegrasp.model.methods.base import MethodUnavailable
from forcegrasp.model.objects import load_object
from forcegrasp.model.objects.primitives import make_shape
from forcegrasp.model.optimize import OptimConfig

NO_FORCE = dataclasses.replace(TINY_GENERATOR, force_branch=False)
FAST = OptimConfig(stage2_steps=20, stage3_steps=10, min_steps=5)


@pytest.fixture(scope="module")
def box():
    return load_object(make_shape("box", extents=(0.05, 0.05, 0.08)), n_samples=512, seed=0)


def _patch_maps() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points on the plane z = 0 in four patches far apart, contact and part maps on them:
    part 1 (mass 6 x 0.9), part 2 (two clusters: 4 x 0.8 near x = 0.3, 2 x 0.9 near x = -0.3),
    part 5 (5 x 0.5), part 7 (2 x 0.3: the smallest)."""
    pts, c, p = [], [], []

    def patch(x0: float, y0: float, k: int, cval: float, part: int) -> None:
        for j in range(k):
            pts.append([x0 + 0.002 * j, y0, 0.0])
            c.append(cval)
            p.append(part)

    patch(0.0, 0.0, 6, 0.9, 1)
    patch(0.3, 0.0, 4, 0.8, 2)
    patch(-0.3, 0.0, 2, 0.9, 2)
    patch(0.0, 0.3, 5, 0.5, 5)
    patch(0.0, -0.3, 2, 0.3, 7)
    patch(0.3, 0.3, 3, 0.05, 9)  # below the contact threshold: never a keypoint
    x = np.array(pts)
    n = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    return x, n, np.array(c), np.array(p)


def test_force_free_keypoints_follow_contact_mass() -> None:
    x, n, c, p = _patch_maps()
    kp = select_keypoints_without_forces(x, n, c, p)
    assert kp.parts.tolist() == [1, 2, 5]  # the three of largest contact mass, ascending
    assert kp.contact_parts.tolist() == [1, 2, 5, 7]
    assert np.all(kp.forces == 0) and np.isnan(kp.energy)
    # part 2 keeps its heavier cluster (4 x 0.8 = 3.2 > 2 x 0.9 = 1.8), centred on it
    i2 = kp.parts.tolist().index(2)
    np.testing.assert_allclose(kp.centres[i2], [0.3 + 0.003, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(kp.targets, kp.centres + 0.005 * kp.normals, atol=1e-12)
    # a contact-weighted centre: weights 0.9 and 0.1 on two points of one part
    two = select_keypoints_without_forces(
        np.array([[0.0, 0, 0], [0.01, 0, 0]]), np.tile([0, 0, 1.0], (2, 1)),
        np.array([0.9, 0.12]), np.array([4, 4]),
    )  # fmt: skip
    np.testing.assert_allclose(two.centres[0], [0.01 * 0.12 / 1.02, 0, 0], atol=1e-12)
    none = select_keypoints_without_forces(x, n, np.zeros(len(x)), p)
    assert none.n_keypoints == 0


def test_mean_force_maps_replace_every_force() -> None:
    maps = SampledMaps(
        np.full((2, 5), 0.3), np.zeros((2, 5), np.int64), np.arange(10.0).reshape(2, 5)
    )
    got = with_mean_force(maps, 0.42)
    assert got.force is not None and np.all(got.force == 0.42)
    assert got.contact is maps.contact and got.part is maps.part
    with pytest.raises(ValueError):
        with_mean_force(maps, float("nan"))


def test_avg_force_keypoints_carry_the_mean_times_their_points(box) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    maps, kps, res = avg_force_grasps(
        model, ForceBins(), 0.25, box, 2, np.array([0, 0, -1.0]), seed=0, optim_config=FAST
    )
    assert maps.force is not None and np.all(maps.force == 0.25)
    for i, kp in enumerate(kps):
        cands = {h: kp.candidates[int(h)][kp.chosen_cluster[int(h)]] for h in kp.parts}
        sizes = np.array([len(cands[h].point_ids) for h in kp.parts])
        np.testing.assert_allclose(kp.forces, 0.25 * sizes, rtol=1e-12)
        # the contact and parts are the full model's own sample (same seed), only forces differ
        ref = sample_maps(model, ForceBins(), box, 2, np.array([0, 0, -9.81]), seed=0)
        np.testing.assert_array_equal(maps.part[i], ref.part[i])
    assert np.isfinite(res.losses["total"]).all() and res.hand.batch_size == 2


def test_no_force_grasps_use_force_free_keypoints(box) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(NO_FORCE).eval()
    maps, kps, res = no_force_grasps(
        model, ForceBins(), box, 2, np.array([0, 0, -1.0]), seed=0, optim_config=FAST
    )
    assert maps.force is None
    for i, kp in enumerate(kps):
        want = select_keypoints_without_forces(
            box.points, box.normals, maps.contact[i], maps.part[i]
        )
        assert kp.parts.tolist() == want.parts.tolist() and np.all(kp.forces == 0)
    assert np.isfinite(res.losses["total"]).all()
    with pytest.raises(ValueError, match="without the force branch"):
        no_force_grasps(
            ForceAwareGenerator(TINY_GENERATOR), ForceBins(), box, 1, np.array([0, 0, -1.0]), 0
        )


def _isolated_registry(monkeypatch) -> None:
    monkeypatch.setattr(registry, "_FACTORIES", dict(registry._FACTORIES))
    monkeypatch.setattr(registry, "_INSTANCES", dict(registry._INSTANCES))
    for name in ("force-aware", "avg-force", "no-force"):
        registry.unregister_method(name)
        registry.unregister_method(f"{name}-checked")


def test_ablations_are_registered_only_with_their_checkpoints(tmp_path, monkeypatch) -> None:
    _isolated_registry(monkeypatch)
    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(tmp_path / "absent.pt"))
    monkeypatch.setenv("FORCEGRASP_NO_FORCE_CHECKPOINT", str(tmp_path / "absent_nf.pt"))
    registry.register_ablations()
    assert not {"avg-force", "no-force", "avg-force-checked", "no-force-checked"} & set(
        registry.method_names()
    )
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "nf.pt", ForceAwareGenerator(NO_FORCE), ForceBins())
    monkeypatch.setenv("FORCEGRASP_NO_FORCE_CHECKPOINT", str(tmp_path / "nf.pt"))
    registry.register_ablations()
    assert {"no-force", "no-force-checked"} <= set(registry.method_names())
    assert not {"avg-force", "avg-force-checked"} & set(registry.method_names())
    save_checkpoint(tmp_path / "fa.pt", ForceAwareGenerator(TINY_GENERATOR), ForceBins(), None, 0.3)
    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(tmp_path / "fa.pt"))
    registry.register_ablations()
    assert {"avg-force", "no-force", "avg-force-checked"} <= set(registry.method_names())


def test_methods_refuse_the_wrong_checkpoints(tmp_path, monkeypatch) -> None:
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "full_no_mean.pt", ForceAwareGenerator(TINY_GENERATOR), ForceBins())
    monkeypatch.setenv("FORCEGRASP_NO_FORCE_CHECKPOINT", str(tmp_path / "full_no_mean.pt"))
    with pytest.raises(MethodUnavailable, match="has a force branch"):
        NoForceMethod().load()
    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(tmp_path / "full_no_mean.pt"))
    with pytest.raises(MethodUnavailable, match="no training mean contact force"):
        AvgForceMethod().load()
    monkeypatch.setenv("FORCEGRASP_NO_FORCE_CHECKPOINT", str(tmp_path / "absent.pt"))
    with pytest.raises(MethodUnavailable, match="no no-force generator checkpoint"):
        NoForceMethod().load()


def test_pipeline_serves_both_ablations(tmp_path, monkeypatch, box) -> None:
    from forcegrasp.model import pipeline

    _isolated_registry(monkeypatch)
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "nf.pt", ForceAwareGenerator(NO_FORCE), ForceBins())
    save_checkpoint(tmp_path / "fa.pt", ForceAwareGenerator(TINY_GENERATOR), ForceBins(), None, 0.3)
    monkeypatch.setenv("FORCEGRASP_NO_FORCE_CHECKPOINT", str(tmp_path / "nf.pt"))
    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(tmp_path / "fa.pt"))
    registry.register_ablations()
    nf = pipeline.generate(box, 1, seed=0, method="no-force", return_maps=True).grasps[0]
    assert nf.force is None and nf.contact is not None and nf.contact.shape == (512,)
    assert nf.keypoint_parts is not None and len(nf.keypoint_parts) >= 1
    assert np.isfinite(nf.joints).all()
    avg = pipeline.generate(box, 1, seed=0, method="avg-force", return_maps=True).grasps[0]
    assert avg.force is not None and np.allclose(avg.force, 0.3)
    assert np.isfinite(avg.joints).all()
