"""Candidates per grasp in the generator methods: the least-energy draws optimised together, and the
grasp kept whose contacts hold best under many gravity directions (``force_aware.candidate_draws``,
``least_direction_energy``, ``optimize.assess.direction_energies``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR

from forcegrasp.model.force_aware import (
    PROGRESS_DRAWS,
    PROGRESS_RANKING,
    RANKING_AFTER_STEPS,
    RANKING_MAX_DEPTH_MM,
    SampledMaps,
    candidate_draws,
    force_aware_grasps,
    force_keypoints,
    least_direction_energy,
    least_energy_draw,
    least_energy_draws,
    ranked_draws,
    sample_maps,
)
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.methods.force_aware import ForceAwareMethod
from forcegrasp.model.objects import load_object
from forcegrasp.model.objects.primitives import make_shape
from forcegrasp.model.optimize import OptimConfig
from forcegrasp.model.optimize.assess import direction_energies, ranking_directions

DOWN = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def box():
    return load_object(make_shape("box", extents=(0.05, 0.05, 0.08)), n_samples=512, seed=0)


def kp(e: float, **kw: object) -> SimpleNamespace:
    return SimpleNamespace(energy=e, parts=np.array([0]), **kw)


def test_least_energy_draws_orders_by_energy_from_the_single_choice() -> None:
    kps = [kp(3.0), None, kp(1.0), kp(2.0), kp(1.0)]
    assert least_energy_draws(kps, 3) == [2, 4, 3]  # ties in draw order
    assert least_energy_draws(kps, 1) == [least_energy_draw(kps)]
    assert least_energy_draws(kps, 10) == [2, 4, 3, 0]  # fewer when fewer draws have keypoints
    assert least_energy_draws([None, None], 2) == []
    with pytest.raises(ValueError, match="keep"):
        least_energy_draws(kps, 0)


def test_least_energy_draws_reads_no_further_than_it_needs() -> None:
    """Once ``keep`` draws hold (energy 0) no later draw can come before them: the rest of a lazy
    iterable is never judged."""
    read: list[int] = []

    def lazy():
        for i, e in enumerate([2.0, 0.0, 5.0, 0.0, 0.0, 0.0]):
            read.append(i)
            yield kp(e)

    assert least_energy_draws(lazy(), 2) == [1, 3]
    assert read == [0, 1, 2, 3]


@pytest.mark.parametrize("keep", [1, 2, 3])
def test_a_batched_rule_judges_the_same_draws_in_waves(keep) -> None:
    """A rule with ``many`` is handed draw ``j`` of every grasp still short of ``keep`` held draws
    at once; the draws it judges and the choices are those of the one-draw-at-a-time order."""
    energies = [[2.0, 0.0, 5.0, 0.0, 1.0], [0.0, 0.0, 0.0, 3.0, 0.0], [None, 4.0, None, 0.0, 2.0]]
    k = 5

    def judge(i: int) -> SimpleNamespace | None:
        e = energies[i // k][i % k]
        return None if e is None else kp(e, draw=i)

    one: list[int] = []
    batched: list[list[int]] = []

    def single(obj, maps, i):
        one.append(i)
        return judge(i)

    class Batched:
        def __call__(self, obj, maps, i):
            raise AssertionError("judged one at a time")

        def many(self, obj, maps, rows):
            batched.append(list(rows))
            return [judge(i) for i in rows]

    want = ranked_draws(None, 3, k, None, single, keep)
    got = ranked_draws(None, 3, k, None, Batched(), keep)
    assert [[r for r, _ in g] for g in got] == [[r for r, _ in g] for g in want]
    assert sorted(r for rows in batched for r in rows) == sorted(one)
    assert len(batched) <= k and all(len(rows) <= 3 for rows in batched)


def test_the_ranked_variants_optimise_several_candidates(tiny_force_aware) -> None:
    """``force-aware`` optimises one draw per grasp; ``force-aware-ranked`` and
    ``avg-force-ranked`` optimise ``CANDIDATES_PER_GRASP`` and say so in their name."""
    from forcegrasp.model.force_aware import CANDIDATES_PER_GRASP, check_candidates
    from forcegrasp.model.methods.registry import _FACTORIES

    assert _FACTORIES["force-aware"]().candidates == 1
    for name in ("force-aware-ranked", "avg-force-ranked"):
        m = _FACTORIES[name]()
        assert m.candidates == CANDIDATES_PER_GRASP > 1 and m.name == name
    assert ForceAwareMethod(draws_per_grasp=1, candidates=3).candidates == 1  # nothing to rank
    with pytest.raises(ValueError, match="candidates"):
        check_candidates(0)


def test_candidate_draws_keeps_the_least_energy_draws_of_each_grasp(box) -> None:
    torch.manual_seed(0)
    model, bins = ForceAwareGenerator(TINY_GENERATOR).eval(), ForceBins()
    energies = {0: 5.0, 1: 1.0, 2: 4.0, 3: 0.0, 4: None, 5: None}  # grasp 1: one draw only

    def rule(obj, maps, i):
        e = energies[i]
        return None if e is None else kp(e, draw=i)

    maps, kps, owner = candidate_draws(model, bins, box, 2, DOWN, 5, rule, None, 3, 3, 2)
    assert owner == [0, 0, 1]
    assert [k.draw for k in kps] == [1, 2, 3]  # least energy first within each grasp
    pool = sample_maps(model, bins, box, 6, DOWN, seed=5)
    np.testing.assert_array_equal(maps.contact, pool.contact[[1, 2, 3]])
    np.testing.assert_array_equal(maps.force, pool.force[[1, 2, 3]])
    with pytest.raises(ValueError, match="candidates"):
        candidate_draws(model, bins, box, 2, DOWN, 5, rule, None, 3, 3, 0)


def test_direction_energies_are_the_weight_for_a_hand_that_touches_nothing(box, layer) -> None:
    """A hand 1 m away has no part in contact: in every direction the object falls, |g|^2."""
    with torch.no_grad():
        far = layer(transl=torch.tensor([[1.0, 0.0, 0.0]]))
    e = direction_energies(box, far, ranking_directions(4))
    assert e.shape == (1, 4)
    np.testing.assert_allclose(e, 9.81**2, rtol=1e-9)


def test_ranking_directions_are_unit_spread_and_off_the_axes() -> None:
    d = ranking_directions()
    assert d.shape == (16, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    assert np.abs(d).max() < 0.999  # none along an axis of the object's frame
    assert np.linalg.norm(d.mean(0)) < 0.1  # spread over the sphere, no side favoured
    np.testing.assert_array_equal(d, ranking_directions())  # fixed: the same every call


def test_least_direction_energy_takes_the_least_sum_per_grasp(box, layer) -> None:
    """Rows by the least summed energy within each grasp's candidates: a hand that touches the box
    beats one that touches nothing, and a grasp with one candidate keeps it."""
    with torch.no_grad():  # the touching hands rest against the box's bottom and side, < 2 mm in
        hands = layer(transl=torch.tensor([[1.0, 0, 0], [0, 0, -0.07], [1.0, 0, 0], [0, 0.05, 0]]))
    dirs = ranking_directions(8)
    rows, total, depth = least_direction_energy(box, hands, [0, 0, 1, 1], dirs)
    e = direction_energies(box, hands, dirs).sum(1)
    assert depth.shape == (4,) and (depth < RANKING_MAX_DEPTH_MM).all()
    np.testing.assert_allclose(total, e)
    assert e[1] < e[0] and e[3] < e[2]  # the touching hands hold in some directions
    assert rows == [1, 3]
    rows, _, _ = least_direction_energy(box, hands, [0, 1, 1, 2], dirs)
    assert rows == [0, 1, 3]


def test_a_hand_sunk_into_the_object_ranks_after_a_shallow_one(box, layer) -> None:
    """A hand pushed into the box touches it all round and holds in the QP, but it is deeper than
    the distinction test allows: the shallow candidate of its grasp comes first, and the deep one
    is kept only where no shallow one exists."""
    with torch.no_grad():
        hands = layer(transl=torch.tensor([[0, 0, -0.07], [0, 0, -0.06], [0, 0, -0.06]]))
    dirs = ranking_directions(8)
    _, total, depth = least_direction_energy(box, hands, [0, 1, 2], dirs)
    assert depth[0] < RANKING_MAX_DEPTH_MM <= depth[1]
    assert total[1] < total[0]  # the sunk hand holds better in the QP
    rows, _, _ = least_direction_energy(box, hands, [0, 0, 1], dirs)
    assert rows == [0, 2]


def test_force_aware_grasps_with_candidates_keeps_the_best_held_candidate(box, layer) -> None:
    """With 2 candidates per grasp the result has one grasp per request, each the candidate of
    least summed direction energy among its own (among the shallow ones where there are any), with
    its maps, keypoints and hand."""
    torch.manual_seed(0)
    model, bins = ForceAwareGenerator(TINY_GENERATOR).eval(), ForceBins()
    cfg = OptimConfig(stage2_steps=20, stage3_steps=10, min_steps=5)
    args = (model, bins, box, 2, np.array([0, 0, -1.0]), 3)
    maps, kps, res = force_aware_grasps(
        *args, layer=layer, optim_config=cfg, draws_per_grasp=4, candidates=2
    )
    assert maps.contact.shape == (2, 512) and len(kps) == 2 and res.hand.batch_size == 2
    assert res.global_orient.shape == (2, 3) and len(res.keypoints) == 2
    chosen = res.losses["direction_qp_energy"]
    assert chosen.shape == (2,) and np.isfinite(chosen).all()
    # the energy recorded is the chosen hand's own (the rows were taken together)
    again = direction_energies(box, res.hand).sum(1)
    np.testing.assert_allclose(chosen, again, rtol=1e-3, atol=1e-6)
    # each kept candidate is one of its grasp's least-energy draws and the least held of them
    from forcegrasp.model.force_aware import optimise_on_maps, select_draws

    rule = force_keypoints(DOWN)
    pool_maps, pool_kps, owner = candidate_draws(model, bins, box, 2, DOWN, 3, rule, None, 3, 4, 2)
    pool_res = optimise_on_maps(box, pool_maps, pool_kps, 3, layer, cfg)
    rows, total, depth = least_direction_energy(box, pool_res.hand, owner)
    np.testing.assert_array_equal(maps.contact, select_draws(pool_maps, rows).contact)
    np.testing.assert_allclose(res.losses["ranking_depth_mm"], depth[rows])
    for i, r in enumerate(rows):
        group = [j for j, o in enumerate(owner) if o == i]
        shallow = [j for j in group if depth[j] < RANKING_MAX_DEPTH_MM] or group
        assert total[r] == min(total[j] for j in shallow)
        assert float(kps[i].energy) == float(pool_kps[r].energy)
    torch.testing.assert_close(res.hand.vertices, pool_res.hand.vertices[rows])


def test_one_candidate_is_the_single_least_energy_draw(box, layer) -> None:
    """``candidates=1`` is the method as it was: the least-energy draw, optimised alone, with no
    ranking energy."""
    torch.manual_seed(0)
    model, bins = ForceAwareGenerator(TINY_GENERATOR).eval(), ForceBins()
    cfg = OptimConfig(stage2_steps=10, stage3_steps=5, min_steps=3)
    args = (model, bins, box, 2, np.array([0, 0, -1.0]), 3)
    maps, kps, res = force_aware_grasps(
        *args, layer=layer, optim_config=cfg, draws_per_grasp=4, candidates=1
    )
    assert "direction_qp_energy" not in res.losses
    rule = force_keypoints(DOWN)
    ranked, ranked_kps, _ = candidate_draws(model, bins, box, 2, DOWN, 3, rule, None, 3, 4, 1)
    assert isinstance(ranked, SampledMaps)
    np.testing.assert_array_equal(maps.contact, ranked.contact)
    assert [float(k.energy) for k in kps] == [float(k.energy) for k in ranked_kps]


def test_take_selects_rows_of_hand_and_result(box, layer) -> None:
    from forcegrasp.model.optimize import optimize_grasp

    n = len(box.points)
    maps = [(np.full(n, 0.5 if i else 0.2), np.full(n, 1), np.ones(n)) for i in range(3)]
    cfg = OptimConfig(stage2_steps=5, stage3_steps=3, min_steps=2)
    res = optimize_grasp(box, maps, layer=layer, batch_size=3, seed=0, config=cfg)
    sub = res.take([2, 0])
    assert sub.hand.batch_size == 2
    torch.testing.assert_close(sub.hand.vertices, res.hand.vertices[[2, 0]])
    torch.testing.assert_close(sub.transl, res.transl[[2, 0]])
    assert sub.keypoints == [res.keypoints[2], res.keypoints[0]]
    for k, v in res.losses.items():
        np.testing.assert_array_equal(sub.losses[k], np.asarray(v)[[2, 0]])
    assert sub.hand.faces is res.hand.faces and sub.hand.model == res.hand.model


def test_draws_without_an_energy_are_taken_in_draw_order() -> None:
    """The force-free rule computes no energy (NaN): its draws count as tied, in draw order."""
    kps = [None, kp(float("nan")), kp(float("nan")), kp(float("nan"))]
    assert least_energy_draws(kps, 2) == [1, 2]


def test_no_force_ranked_optimises_its_first_draws_and_keeps_the_best_held(box, layer) -> None:
    import dataclasses

    from forcegrasp.model.ablations import force_free_keypoints, no_force_grasps
    from forcegrasp.model.force_aware import optimise_on_maps
    from forcegrasp.model.methods.registry import _FACTORIES

    torch.manual_seed(0)
    model = ForceAwareGenerator(dataclasses.replace(TINY_GENERATOR, force_branch=False)).eval()
    bins = ForceBins()
    cfg = OptimConfig(stage2_steps=10, stage3_steps=5, min_steps=3)
    maps, kps, res = no_force_grasps(
        model, bins, box, 2, np.array([0, 0, -1.0]), 3, layer, cfg, candidates=2
    )
    assert res.hand.batch_size == 2 and "direction_qp_energy" in res.losses
    pool, pool_kps, owner = candidate_draws(
        model, bins, box, 2, DOWN, 3, force_free_keypoints, None, 3, 2, 2
    )
    assert owner == [0, 0, 1, 1]  # both draws of each grasp, none pre-selected
    pool_res = optimise_on_maps(box, pool, pool_kps, 3, layer, cfg)
    rows, _, _ = least_direction_energy(box, pool_res.hand, owner)
    np.testing.assert_array_equal(maps.contact, pool.contact[rows])
    assert _FACTORIES["no-force-ranked"]().candidates > 1


@pytest.mark.parametrize(("candidates", "stage3"), [(1, 8), (2, 8), (2, RANKING_AFTER_STEPS + 4)])
def test_progress_rises_through_every_phase_and_ends_at_one(box, layer, candidates, stage3) -> None:
    """``progress`` is called as the work goes: per grasp of the draws, per optimiser step and,
    ranked, per candidate of the QP ranking (at the end of stage 3 or partway, where the ranking
    runs); in [0, 1], never falling, ending at exactly 1. The results are those of a run without
    it."""
    torch.manual_seed(0)
    model, bins = ForceAwareGenerator(TINY_GENERATOR).eval(), ForceBins()
    cfg = OptimConfig(stage2_steps=12, stage3_steps=stage3, min_steps=100)
    args = (model, bins, box, 3, np.array([0, 0, -1.0]), 3)
    kw = {"layer": layer, "optim_config": cfg, "draws_per_grasp": 4, "candidates": candidates}
    seen: list[float] = []
    _, _, res = force_aware_grasps(*args, **kw, progress=seen.append)
    assert seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False)), seen
    draws = [f for f in seen if f <= PROGRESS_DRAWS]
    assert len(draws) >= 3  # one per grasp
    assert len(set(seen)) >= 3 + 12 + stage3  # and one per optimiser step
    if candidates > 1:  # the ranking reports its own share, after its stage-3 step
        after = min(stage3, RANKING_AFTER_STEPS)
        at = PROGRESS_DRAWS + (1 - PROGRESS_DRAWS - PROGRESS_RANKING) * (12 + after) / (12 + stage3)
        assert sum(at < f <= at + PROGRESS_RANKING for f in seen) >= 3
        if after < stage3:  # the remaining steps of the kept candidates, then the end
            assert sum(f > at + PROGRESS_RANKING + 1e-9 for f in seen) == stage3 - after + 1
    _, _, quiet = force_aware_grasps(*args, **kw)
    torch.testing.assert_close(res.hand.vertices, quiet.hand.vertices, rtol=0, atol=0)


def test_an_exception_from_progress_stops_the_work(box, layer) -> None:
    """A cancelled job's callback raises: the optimiser stops at that step, no later one runs."""
    torch.manual_seed(0)
    model, bins = ForceAwareGenerator(TINY_GENERATOR).eval(), ForceBins()
    cfg = OptimConfig(stage2_steps=40, stage3_steps=40, min_steps=100)
    calls: list[float] = []

    class Cancelled(Exception):
        pass

    def cancel_midway(f: float) -> None:
        calls.append(f)
        if f > 0.5:
            raise Cancelled

    with pytest.raises(Cancelled):
        force_aware_grasps(
            model, bins, box, 2, np.array([0, 0, -1.0]), 3, layer=layer, optim_config=cfg,
            draws_per_grasp=2, candidates=2, progress=cancel_midway,
        )  # fmt: skip
    assert (
        calls[-1] > 0.5 and sum(f > 0.5 for f in calls) == 1 and calls[-1] < 1.0 - PROGRESS_RANKING
    )
