"""The full method (generator -> keypoints -> optimiser) and the training-data builder."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR

from forcegrasp.model.force_aware import (
    REDRAW_ROUNDS,
    NoContactPredicted,
    SampledMaps,
    draw_with_keypoints,
    force_aware_grasps,
    force_keypoints,
    keypoints_for_maps,
    least_energy_draw,
    redraw_seed,
    sample_maps,
)
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.methods.force_aware import ForceAwareMethod
from forcegrasp.model.objects import load_object
from forcegrasp.model.objects.frame import rotation_to_down
from forcegrasp.model.objects.primitives import make_shape
from forcegrasp.model.optimize import OptimConfig


@pytest.fixture(scope="module")
def box():
    return load_object(make_shape("box", extents=(0.05, 0.05, 0.08)), n_samples=512, seed=0)


@pytest.mark.parametrize("g", [(0, 0, -1), (0, 0, 1), (1, 0, 0), (0.3, -0.5, 0.2)])
def test_rotation_takes_gravity_to_minus_z(g) -> None:
    gh = np.asarray(g, dtype=float) / np.linalg.norm(g)
    r = rotation_to_down(gh)  # what sample_maps turns the points by
    np.testing.assert_allclose(r @ gh, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_sample_maps_shapes_ranges_and_seed(box) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    a = sample_maps(model, ForceBins(), box, 3, np.array([0, 0, -9.81]), seed=5)
    b = sample_maps(model, ForceBins(), box, 3, np.array([0, 0, -9.81]), seed=5)
    assert a.contact.shape == a.force.shape == a.part.shape == (3, 512)
    assert a.contact.min() >= 0 and a.contact.max() <= 1 and a.force.min() >= 0
    np.testing.assert_array_equal(a.force, b.force)
    c = sample_maps(model, ForceBins(), box, 3, np.array([0, 0, -9.81]), seed=6)
    assert not np.array_equal(a.contact, c.contact)  # another seed, other latents


def test_sample_maps_gives_the_expected_force_of_the_same_draw(box) -> None:
    """``force_expected``: sum_k p_k rep_k of the draw's bin probabilities, within the bins'
    range, and not the soft-argmax ``force`` (which sharpens the same probabilities)."""
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    bins = ForceBins()
    a = sample_maps(model, bins, box, 2, np.array([0, 0, -9.81]), seed=5)
    out = model.sample_one_object(
        torch.as_tensor(box.points, dtype=torch.float32),
        torch.as_tensor(box.normals, dtype=torch.float32),
        2,
        generator=torch.Generator().manual_seed(5),
    )  # gravity is already -z: sample_maps turns nothing
    probs = torch.softmax(out.force_logits, -1).numpy().astype(np.float64)
    np.testing.assert_allclose(a.force_expected, probs @ bins.representatives, rtol=1e-5)
    reps = bins.representatives
    assert a.force_expected.min() >= reps.min() - 1e-9
    assert a.force_expected.max() <= reps.max() + 1e-9
    assert not np.allclose(a.force_expected, a.force)


def test_sample_maps_turns_the_points_so_that_gravity_is_minus_z(box) -> None:
    """The network was trained with gravity -z: the maps for gravity g are the network's maps of
    the points turned by ``rotation_to_down(g)``, and another gravity gives other maps."""
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    g = np.array([0.3, -0.5, 0.2])
    got = sample_maps(model, ForceBins(), box, 2, 9.81 * g, seed=4)
    rot = rotation_to_down(g / np.linalg.norm(g))
    pts = torch.as_tensor(box.points @ rot.T, dtype=torch.float32)[None].repeat(2, 1, 1)
    nrm = torch.as_tensor(box.normals @ rot.T, dtype=torch.float32)[None].repeat(2, 1, 1)
    ref = model.sample(pts, nrm, generator=torch.Generator().manual_seed(4))
    np.testing.assert_allclose(got.contact, ref.contact.numpy(), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(got.part, ref.part.numpy())
    down = sample_maps(model, ForceBins(), box, 2, np.array([0, 0, -9.81]), seed=4)
    assert np.abs(down.contact - got.contact).max() > 1e-3


def test_full_method_chains_maps_keypoints_and_optimiser(box) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    cfg = OptimConfig(stage2_steps=20, stage3_steps=10, min_steps=5)
    maps, kps, res = force_aware_grasps(
        model, ForceBins(), box, 2, np.array([0, 0, -1.0]), seed=0, optim_config=cfg
    )
    assert len(kps) == 2 and res.hand.batch_size == 2
    for i, kp in enumerate(kps):
        # the keypoints the optimiser used are the ones chosen on the sampled maps
        assert set(np.asarray(kp.parts).tolist()) <= set(maps.part[i].tolist())
    assert np.isfinite(res.losses["total"]).all()
    assert torch.isfinite(res.hand.vertices).all()


def test_pipeline_serves_force_aware_from_a_checkpoint(tiny_force_aware, box) -> None:
    """A checkpoint configured by environment variable registers the method; grasps come back in
    the caller's frame with the generator's maps and the keypoints chosen on them."""
    from forcegrasp.model import pipeline

    assert "force-aware" in pipeline.method_names()
    res = pipeline.generate(box, 2, seed=0, method="force-aware", return_maps=True)
    assert len(res.grasps) == 2
    g = res.grasps[0]
    assert g.joints.shape == (21, 3) and np.isfinite(g.joints).all()
    assert g.contact is not None and g.contact.shape == (512,)
    assert g.keypoint_parts is not None and len(g.keypoint_parts) >= 1


def test_missing_checkpoint_is_a_clear_unavailable(tmp_path, monkeypatch) -> None:
    from forcegrasp.model import pipeline

    monkeypatch.setenv("FORCEGRASP_GENERATOR_CHECKPOINT", str(tmp_path / "absent.pt"))
    with pytest.raises(pipeline.MethodUnavailable, match="no generator checkpoint"):
        ForceAwareMethod().load()


def test_training_data_refuses_benchmark_and_unlisted_objects() -> None:
    from forcegrasp.model.data.build import default_object_names, training_object
    from forcegrasp.model.objects import BENCHMARK_OBJECTS

    for name in BENCHMARK_OBJECTS:
        with pytest.raises(ValueError, match="benchmark object"):
            training_object(name)
    with pytest.raises(ValueError, match="not a training object"):
        training_object("048_hammer")  # kept for blind testing (objects.md)
    names = default_object_names(3)
    assert names[:3] == ["shape:0", "shape:1", "shape:2"]
    assert not set(names) & set(BENCHMARK_OBJECTS)
    assert training_object("shape:1").name == "shape:1"


def test_maps_without_contact_fail_clearly(box) -> None:
    n = len(box.points)
    maps = SampledMaps(
        contact=np.full((1, n), 0.08), part=np.zeros((1, n), np.int64), force=np.ones((1, n))
    )
    with pytest.raises(NoContactPredicted, match="largest likelihood 0.080"):
        keypoints_for_maps(box, maps, np.array([0, 0, -9.81]))


def test_an_empty_draw_is_drawn_again_and_the_others_keep_theirs(box) -> None:
    torch.manual_seed(0)
    model, bins, down = (
        ForceAwareGenerator(TINY_GENERATOR).eval(),
        ForceBins(),
        np.array([0, 0, -9.81]),
    )
    full = force_keypoints(down)
    seen: list[int] = []

    def rule(obj, maps, i):  # grasp 1 of the first draw has no keypoint
        seen.append(i)
        return None if len(seen) == 2 else full(obj, maps, i)

    maps, kps = draw_with_keypoints(model, bins, box, 3, down, 5, rule)
    assert seen == [0, 1, 2, 1]  # only grasp 1 is selected again
    first = sample_maps(model, bins, box, 3, down, seed=5)
    again = sample_maps(model, bins, box, 1, down, seed=redraw_seed(5, 1))
    assert redraw_seed(5, 1) not in (5, redraw_seed(5, 2))
    for i in (0, 2):
        np.testing.assert_array_equal(maps.contact[i], first.contact[i])
        np.testing.assert_array_equal(maps.force[i], first.force[i])
    np.testing.assert_array_equal(maps.contact[1], again.contact[0])
    np.testing.assert_array_equal(maps.part[1], again.part[0])
    np.testing.assert_array_equal(kps[1].parts, full(box, again, 0).parts)
    assert all(len(k.parts) > 0 for k in kps)


def test_a_grasp_empty_in_every_round_fails_clearly(box) -> None:
    torch.manual_seed(0)
    model, down = ForceAwareGenerator(TINY_GENERATOR).eval(), np.array([0, 0, -9.81])
    calls: list[int] = []

    def never(obj, maps, i):
        calls.append(i)
        return None if i == 0 else force_keypoints(down)(obj, maps, i)

    with pytest.raises(NoContactPredicted, match=f"grasp 0: .* after {REDRAW_ROUNDS} redraws"):
        draw_with_keypoints(model, ForceBins(), box, 2, down, 5, never)
    assert calls == [0, 1] + [0] * REDRAW_ROUNDS


def test_least_energy_draw_takes_the_first_of_the_least() -> None:
    kp = [SimpleNamespace(energy=e) for e in (3.0, 0.0, 2.0, 0.0)]
    assert least_energy_draw(kp) == 1
    assert least_energy_draw([None, kp[2], kp[0]]) == 1
    with pytest.raises(ValueError, match="no draw"):
        least_energy_draw([None, None])


def test_draws_per_grasp_keeps_the_least_energy_draw_of_each_grasp(box) -> None:
    """K draws per grasp: the n K draws of the same seed, and grasp i keeps the draw of least
    keypoint energy in its block of K, with its own maps and keypoints."""
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    bins, down, k = ForceBins(), np.array([0, 0, -9.81]), 3
    energies = iter([5.0, 1.0, 4.0, 0.0, 7.0, 0.0])  # grasp 0 keeps draw 1, grasp 1 draw 3

    seen: list[int] = []

    def rule(obj, maps, i):
        seen.append(i)
        return SimpleNamespace(parts=np.array([i]), energy=next(energies), draw=i)

    maps, kps = draw_with_keypoints(model, bins, box, 2, down, 5, rule, draws_per_grasp=k)
    assert [kp.draw for kp in kps] == [1, 3]
    assert seen == [0, 1, 2, 3]  # grasp 1 stops at its first draw that holds (energy 0)
    pool = sample_maps(model, bins, box, 2 * k, down, seed=5)
    np.testing.assert_array_equal(maps.contact, pool.contact[[1, 3]])
    np.testing.assert_array_equal(maps.force, pool.force[[1, 3]])
    np.testing.assert_array_equal(maps.force_expected, pool.force_expected[[1, 3]])
    with pytest.raises(ValueError, match="draws_per_grasp"):
        draw_with_keypoints(model, bins, box, 2, down, 5, rule, draws_per_grasp=0)


def test_a_grasp_whose_draws_are_all_empty_is_drawn_again(box) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR).eval()
    bins, down, k = ForceBins(), np.array([0, 0, -9.81]), 2
    calls: list[int] = []

    def rule(obj, maps, i):  # the first 4 calls: grasp 0's two draws empty, grasp 1's two not
        calls.append(i)
        if len(calls) <= 2:
            return None
        return SimpleNamespace(parts=np.array([i]), energy=1.0, call=len(calls))

    maps, kps = draw_with_keypoints(model, bins, box, 2, down, 5, rule, draws_per_grasp=k)
    assert calls == [0, 1, 2, 3, 0]  # then one redraw for grasp 0 (row 0 of the redraw)
    assert kps[1].call == 3 and kps[0].call == 5
    again = sample_maps(model, bins, box, 1, down, seed=redraw_seed(5, 1))
    np.testing.assert_array_equal(maps.contact[0], again.contact[0])
    pool = sample_maps(model, bins, box, 2 * k, down, seed=5)
    np.testing.assert_array_equal(maps.contact[1], pool.contact[2])
