"""The checked variants of the generator methods (``methods.checked``): a pool from the wrapped
method, ranked by the synthesizer's checked ranking (QP score, then the MuJoCo hold test)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.model.methods import registry
from forcegrasp.model.methods.base import CanonicalGrasps
from forcegrasp.model.methods.checked import CheckedMethod, select_grasps
from forcegrasp.model.methods.reference import ReferenceMethod
from forcegrasp.model.objects import load_object
from forcegrasp.model.objects.primitives import make_shape

DOWN = np.array([0.0, 0.0, -1.0])


@pytest.fixture(scope="module")
def box():
    return load_object(make_shape("box", extents=(0.05, 0.05, 0.08)), n_samples=512, seed=0)


@pytest.fixture(scope="module")
def wrap():
    m = ReferenceMethod("heuristic-wrap")
    m.load()
    return m


def test_select_grasps_keeps_every_field_aligned(box, wrap) -> None:
    pool = wrap.synthesize(box, 3, DOWN, 0, None)
    rng = np.random.default_rng(0)
    n = len(box.points)
    full = CanonicalGrasps(
        hand=pool.hand,
        keypoint_parts=[np.array([i]) for i in range(3)],
        keypoint_points=[rng.normal(size=(1, 3)) for _ in range(3)],
        keypoint_forces=[np.array([float(i)]) for i in range(3)],
        contact=rng.random((3, n)),
        part=rng.integers(0, 16, (3, n)),
        force=rng.random((3, n)),
        energies=[{"i": float(i)} for i in range(3)],
    )
    got = select_grasps(full, [2, 0])
    assert got.hand.batch_size == 2
    for j, i in enumerate([2, 0]):
        assert torch.equal(got.hand.vertices[j], pool.hand.vertices[i])
        assert torch.equal(got.hand.transl[j], pool.hand.transl[i])
        assert torch.equal(got.hand.hand_pose[j], pool.hand.hand_pose[i])
        assert got.keypoint_parts is not None and got.keypoint_parts[j][0] == i
        assert got.energies is not None and got.energies[j]["i"] == i
        assert got.contact is not None and got.force is not None and got.part is not None
        np.testing.assert_array_equal(got.contact[j], full.contact[i])
        np.testing.assert_array_equal(got.part[j], full.part[i])
        np.testing.assert_array_equal(got.force[j], full.force[i])
    assert torch.equal(got.hand.faces, pool.hand.faces)
    bare = select_grasps(CanonicalGrasps(hand=pool.hand), [1])
    assert bare.contact is None and bare.energies is None and bare.keypoint_parts is None


def test_checked_returns_the_pool_grasp_that_holds(box, wrap) -> None:
    """The returned grasp is one of the wrapped method's pool, hold-tested, and it held whenever
    any grasp of the pool holds under the request's gravity (tested here on its own)."""
    from forcegrasp.model.optimize.hold_check import hold_test

    k = 3
    got = CheckedMethod(wrap, candidates_per_grasp=k).synthesize(box, 1, DOWN, 0, None)
    pool = wrap.synthesize(box, k, DOWN, 0, None)
    assert got.hand.batch_size == 1
    same = [torch.equal(got.hand.vertices[0], pool.hand.vertices[i]) for i in range(k)]
    assert sum(same) >= 1
    e = got.energies[0] if got.energies else {}
    assert e["hold_tested"] == 1.0 and np.isfinite(e["score"])
    parts = [p for p in box.convex_parts() if len(p.vertices) >= 4]
    held = [hold_test(pool.hand.mesh(i), box.mesh, parts, DOWN).held for i in range(k)]
    if any(held):
        assert e["hold_held"] == 1.0
        assert held[same.index(True)]


def test_held_ranks_by_the_request_gravity_alone(box, wrap) -> None:
    """The ``-held`` variant: the same pool and QP ranking, hold-tested under the request's
    gravity only; the six-direction read-out is never run, while ``-checked`` runs it."""
    k = 3
    held = CheckedMethod(wrap, candidates_per_grasp=k, six_directions=False)
    six = CheckedMethod(wrap, candidates_per_grasp=k)
    assert held.name == "heuristic-wrap-held" and six.name == "heuristic-wrap-checked"
    e_held = held.synthesize(box, 1, DOWN, 0, None).energies[0]  # type: ignore[index]
    e_six = six.synthesize(box, 1, DOWN, 0, None).energies[0]  # type: ignore[index]
    assert e_held["hold_tested"] == 1.0 and e_six["hold_tested"] == 1.0
    assert e_held["hold_six_held"] < 0 <= e_six["hold_six_held"]


def test_checked_reports_progress_and_refuses_bad_settings(box, wrap) -> None:
    seen: list[float] = []
    CheckedMethod(wrap, candidates_per_grasp=2).synthesize(box, 1, DOWN, 1, seen.append)
    assert seen and seen[-1] == 1.0 and all(0.0 <= s <= 1.0 for s in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False))
    assert any(0.8 < s < 1.0 for s in seen)  # the hold tests report as they run
    with pytest.raises(ValueError, match="candidates_per_grasp"):
        CheckedMethod(wrap, candidates_per_grasp=0)
    with pytest.raises(ValueError, match="n must be"):
        CheckedMethod(wrap, candidates_per_grasp=2).synthesize(box, 0, DOWN, 1, None)


def test_checked_force_aware_is_registered_and_served(tiny_force_aware, box) -> None:
    from forcegrasp.model import pipeline

    assert {"force-aware", "force-aware-checked"} <= set(pipeline.method_names())
    note = registry.benchmark_fn("force-aware-checked").ranking_note  # type: ignore[attr-defined]
    assert "force-aware-checked" in note and "six" in note
    held = registry.benchmark_fn("force-aware-held").ranking_note  # type: ignore[attr-defined]
    assert "force-aware-held" in held and "gravity only" in held
    from forcegrasp.model.methods.force_aware import ForceAwareMethod

    # Served through the pipeline with a pool of 2 (the registered 8 take a minute here).
    registry.register_method("force-aware-checked", lambda: CheckedMethod(ForceAwareMethod(), 2))
    res = pipeline.generate(box, 1, seed=0, method="force-aware-checked", return_maps=True)
    g = res.grasps[0]
    assert len(res.grasps) == 1 and np.isfinite(g.joints).all()
    assert g.contact is not None and g.contact.shape == (512,)
    assert g.keypoint_parts is not None and len(g.keypoint_parts) >= 1
