"""The physics-only synthesizer and the grasp-type pre-shapes (procedural shapes only)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.model.hand.constants import FINGER_JOINTS, FINGER_TIP_KEYPOINT
from forcegrasp.model.optimize import PRESHAPES, SynthConfig, preshape_pose, synthesize
from forcegrasp.model.optimize.candidates import approach_direction
from forcegrasp.model.optimize.optimizer import pose_argument
from forcegrasp.model.optimize.preshapes import hand_frame

FAST = SynthConfig(steps=30, candidates_per_grasp=2, batch_size=4)


@pytest.fixture(scope="module")
def sphere():
    from forcegrasp.model.objects import load_object

    return load_object(trimesh.creation.icosphere(subdivisions=3, radius=0.04))


def test_preshapes_respect_limits_and_curl_towards_the_palm(layer):
    fr = hand_frame(layer)
    flat = layer(hand_pose=pose_argument(layer, torch.zeros(1, 45)))
    for name in PRESHAPES:
        pose = preshape_pose(layer, name)
        assert bool(((pose >= layer.pose_lower - 1e-6) & (pose <= layer.pose_upper + 1e-6)).all())
        out = layer(hand_pose=pose_argument(layer, pose[None]))
        for f in ("index", "middle", "ring", "pinky"):
            k = FINGER_TIP_KEYPOINT[f]
            pip = FINGER_JOINTS[f][1]
            # Flexed fingers leave the palm plane on the palm side and their tips come closer to
            # the palm centre.
            rise = float((out.joints[0, pip] - flat.joints[0, pip]) @ fr.palm_normal.float())
            assert rise > 0.005, (name, f, rise)
            d_flat = float((flat.joints[0, k] - fr.palm_centre.float()).norm())
            d_now = float((out.joints[0, k] - fr.palm_centre.float()).norm())
            assert d_now < d_flat - 0.01, (name, f)


def test_pinch_preshape_brings_thumb_and_index_pads_together(layer):
    def tip_gap(name: str, scale: float) -> float:
        out = layer(hand_pose=pose_argument(layer, preshape_pose(layer, name, scale)[None]))
        j = out.joints[0]
        return float((j[FINGER_TIP_KEYPOINT["thumb"]] - j[FINGER_TIP_KEYPOINT["index"]]).norm())

    flat = layer(hand_pose=pose_argument(layer, torch.zeros(1, 45))).joints[0]
    flat_gap = float(
        (flat[FINGER_TIP_KEYPOINT["thumb"]] - flat[FINGER_TIP_KEYPOINT["index"]]).norm()
    )
    for name in ("precision_pinch", "tripod"):
        # Closed: the tips meet; the start (open_scale) leaves an aperture for an object.
        assert tip_gap(name, 1.0) < 0.015
        assert 0.03 < tip_gap(name, PRESHAPES[name].open_scale) < flat_gap


def test_approach_directions_oppose_gravity():
    rng = np.random.default_rng(0)
    up = np.array([0.0, 0.0, 1.0])
    below = np.array([approach_direction(up, True, rng) @ up for _ in range(200)])
    side = np.array([approach_direction(up, False, rng) @ up for _ in range(200)])
    assert below.min() >= 0.85 - 1e-9
    assert side.min() >= 0.15 - 1e-9 and side.max() <= 0.85 + 1e-9


def test_synthesize_returns_ranked_grasps_with_maps_and_is_deterministic(layer, sphere):
    a = synthesize(sphere, 2, seed=3, config=FAST, layer=layer, progress=False)
    assert len(a) == 2 and a.candidates == 4 and a.hand.batch_size == 2
    n = sphere.points.shape[0]
    assert a.contact.shape == (2, n) and a.part.shape == (2, n) and a.force.shape == (2, n)
    assert (a.force >= 0).all() and (a.contact >= 0).all() and (a.contact <= 1).all()
    scores = [g.energies["score"] for g in a]
    assert scores == sorted(scores)
    for g in a:
        assert g.grasp_type in PRESHAPES
        assert g.keypoint_points.shape == (len(g.keypoint_parts), 3)
        assert 0.0 <= g.energies["fc_energy"] <= 9.81**2 + 1e-6
        # Force maps carry what the QP solved for, spread over the contact points (a part with no
        # contact point above 0.11 drops its force).
        assert g.force.sum() <= g.energies["qp_force_n"] + 1e-6
    b = synthesize(sphere, 2, seed=3, config=FAST, layer=layer, progress=False)
    assert np.array_equal(a.hand.vertices.numpy(), b.hand.vertices.numpy())


def test_synthesize_refuses_bad_arguments(layer, sphere):
    with pytest.raises(ValueError, match="gravity"):
        synthesize(sphere, 1, gravity=(0.0, 0.0, 0.0), layer=layer, config=FAST, progress=False)
    with pytest.raises(ValueError, match="n must"):
        synthesize(sphere, 0, layer=layer, config=FAST, progress=False)


def test_checked_config_opens_every_candidate_to_the_hold_test() -> None:
    from forcegrasp.model.optimize.config import (
        CHECKED_CANDIDATES,
        CHECKED_CANDIDATES_PER_GRASP,
        checked_config,
    )

    c = checked_config()
    assert c.hold_check and c.hold_check_six
    assert c.pool_size(1) == CHECKED_CANDIDATES
    # one grasp asked for: the check may try every candidate before it gives up
    assert c.hold_check_max >= c.pool_size(1)
    # a larger request shares a pool that grows more slowly than n * 24
    assert c.pool_size(8) == 8 * CHECKED_CANDIDATES_PER_GRASP < 8 * CHECKED_CANDIDATES
    assert c.hold_check_max * 8 >= c.pool_size(8)


def test_synthesize_optimises_the_pool_floor(layer, sphere):
    cfg = FAST.with_(candidate_pool_min=5)
    res = synthesize(sphere, 1, layer=layer, config=cfg, progress=False)
    assert res.candidates == 5 and len(res.grasps) == 1
    res = synthesize(sphere, 3, layer=layer, config=cfg, progress=False)
    assert res.candidates == 6 and len(res.grasps) == 3


def test_hold_check_rounds_add_pools_until_enough_hold(layer, sphere):
    # A depth limit of 0 mm counts no candidate as held, so every round allowed is run.
    cfg = FAST.with_(hold_check=True, hold_check_six=False, hold_check_max_depth_mm=0.0)
    one = synthesize(sphere, 1, layer=layer, config=cfg, progress=False)
    three = synthesize(
        sphere, 1, layer=layer, config=cfg.with_(hold_check_rounds=3), progress=False
    )
    assert one.candidates == cfg.pool_size(1) and three.candidates == 3 * cfg.pool_size(1)
    assert three.timings["retry_s"] > 0.0 and one.timings["retry_s"] == 0.0
    best = three.grasps[0].energies
    assert best["hold_tested"] == 1.0
    # The first round is the same pool as without retries; the winner is the best of all rounds.
    first = one.grasps[0].energies
    from forcegrasp.model.optimize.synthesize import hold_key

    assert hold_key(best, cfg) <= hold_key(first, cfg)
    seen: list[float] = []
    synthesize(sphere, 1, layer=layer, config=cfg.with_(hold_check_rounds=2), progress=seen.append)
    assert seen[-1] == 1.0 and all(a <= b for a, b in zip(seen, seen[1:], strict=False))
