"""The paper's full method: generator -> keypoints -> keypoint-guided optimiser.

For each requested grasp the generator samples force-aware contact maps on the object's points
(contact likelihood, hand part, normal-force bin decoded by soft-argmax); the keypoints are chosen on
those maps by stability energy (``forcegrasp.model.keypoints``); the hand is fitted by the two-stage
initialisation and keypoint-guided optimisation (``forcegrasp.model.optimize.optimize_grasp``).

The network was trained with gravity along -z of the object frame, so the points are turned into a
frame where the requested gravity is -z before they go in; the maps are per point, so they need no
turning back.

Departures, each measured (the README's "The learned generator: status"): each grasp keeps the
least-energy of ``DRAWS_PER_GRASP`` draws (``draw_with_keypoints``); with ``candidates`` > 1 (the
``-ranked`` methods) several of them are optimised and the hand that holds best under many
gravity directions partway through the optimiser is kept and finished (``candidate_draws``,
``least_direction_energy``, ``RANKING_AFTER_STEPS``).
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.network import ForceAwareGenerator
from forcegrasp.model.gravity import gravity_from_direction
from forcegrasp.model.methods.base import GenerationFailed
from forcegrasp.model.objects.frame import rotation_to_down, unit_gravity
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.progress import Progress, progress_span

CHECKPOINT_ENV = "FORCEGRASP_GENERATOR_CHECKPOINT"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "generator" / "data" / "force_aware.pt"


def checkpoint_path() -> Path:
    """``$FORCEGRASP_GENERATOR_CHECKPOINT`` or the shipped checkpoint."""
    env = os.environ.get(CHECKPOINT_ENV)
    return Path(env).expanduser() if env else DEFAULT_CHECKPOINT


@dataclass
class SampledMaps:
    """Generator samples for one object. Shapes: B grasps, N points.

    contact (B, N) in [0, 1]; part (B, N) int 0..15; force (B, N) newtons (soft-argmax decoded),
    None from a generator without the force branch (``GeneratorConfig.force_branch=False``);
    force_expected (B, N) newtons, the same draw's expected force under its bin probabilities
    (``sum_k p_k rep_k``, no sharpening), None where ``force`` is None or not computed."""

    contact: np.ndarray
    part: np.ndarray
    force: np.ndarray | None
    force_expected: np.ndarray | None = None


def sample_maps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
) -> SampledMaps:
    """Draw ``n`` sets of maps on ``obj.points`` for gravity direction ``gravity`` (canonical frame)."""
    rot = rotation_to_down(unit_gravity(gravity))
    pts = torch.as_tensor(obj.points @ rot.T, dtype=torch.float32)
    nrm = torch.as_tensor(obj.normals @ rot.T, dtype=torch.float32)
    out = model.sample_one_object(pts, nrm, n, generator=torch.Generator().manual_seed(int(seed)))
    force = expected = None
    if out.force_logits is not None:
        probs = torch.softmax(out.force_logits, -1)
        decoded = bins.decode(probs)
        assert isinstance(decoded, torch.Tensor)
        force = decoded.numpy().astype(np.float64)
        reps = torch.as_tensor(bins.representatives, dtype=probs.dtype)
        expected = (probs @ reps).numpy().astype(np.float64)
    return SampledMaps(
        contact=out.contact.numpy().astype(np.float64),
        part=out.part.numpy().astype(np.int64),
        force=force,
        force_expected=expected,
    )


class NoContactPredicted(GenerationFailed):
    """The generator's maps for a grasp have no contact point, so no keypoint can be chosen."""

    @classmethod
    def for_grasp(cls, index: int, contact: np.ndarray, redraws: int = 0) -> NoContactPredicted:
        """The error for grasp ``index`` whose contact map ``contact (N,)`` gave no keypoint, after
        ``redraws`` fresh draws."""
        tries = f" after {redraws} redraws" if redraws else ""
        return cls(
            f"grasp {index}: the generator predicted no contact{tries} (largest likelihood "
            f"{float(contact.max()):.3f}); is the checkpoint trained?"
        )


REDRAW_ROUNDS = 3
"""A grasp whose sampled maps give no keypoint is drawn again, with a fresh seed, up to this many
times before the request fails (``draw_with_keypoints``)."""

DRAWS_PER_GRASP = 8
"""Generator draws per returned grasp of ``force-aware`` and ``avg-force``: each grasp keeps the draw
whose keypoints have the least stability energy (``draw_with_keypoints``). 8, as
``methods.checked.CANDIDATES_PER_GRASP``, chosen before any other value was run. On 160
training-object grasps it raised the stable share from 62.5 to 80.0 % and the 1 s share from 33.8
to 48.8 %; 16 did no better (``benchmarks/results/draw_selection_trial``). 1 is the paper's
single draw."""

PROGRESS_DRAWS = 0.2
"""Share of ``force_aware_grasps``'s progress given to the draws and keypoint selections (about their
share of the time at batch 16 on one thread; the optimiser takes most of the rest)."""

PROGRESS_RANKING = 0.1
"""Share of the progress of a ranked ``force_aware_grasps`` given to the QP under many directions."""

CANDIDATES_PER_GRASP = 5
"""Candidates optimised per returned grasp by the ``-ranked`` variants (``force-aware-ranked``,
``avg-force-ranked``): the draws of least keypoint energy among each grasp's ``DRAWS_PER_GRASP``
(``candidate_draws``), optimised in one batch; the grasp keeps the optimised hand whose contacts
hold best under gravity from many directions (``least_direction_energy``). ``force-aware`` itself
optimises one (the least-energy draw). The rule was chosen with 3 on 400 training-object rotations
(distinction +4.2 +- 1.5 points against the first alone, ``benchmarks/results/qp_ranking_trial``).
On 160 further training-object rotations with all 8 draws optimised, the gain levelled off at about
5 (distinction +3.1 +- 2.2 with 3, +6.2 +- 2.6 with 5, +6.9 +- 3.0 with 8;
``benchmarks/results/candidates_trial``), and 5 was named before it ran on HO3D (since the end of
2026-12-25; 3 until then). Each candidate costs one optimisation."""

RANKING_MAX_DEPTH_MM = 5.0
"""The ``-ranked`` rule puts a candidate this deep in the object (deepest hand vertex, exact
distance) after the shallower ones of its grasp: the distinction test's depth limit (5 mm), also
the checked ranking's (``SynthConfig.hold_check_max_depth_mm``). Since the end of 2026-12-25."""

RANKING_AFTER_STEPS = 60
"""The ``-ranked`` rule judges its candidates after this many of the optimiser's stage-3 steps
(``optimize.optimizer.Prune``); only each grasp's chosen candidate runs the rest of stage 3
(200 steps), which is most of the time a candidate costs. Chosen on training objects
(``benchmarks/results/staged_ranking_trial``, 160 object rotations) among 0, 20 and 60 steps:
after 60 it chose as well as on the final hands (distinction +0.6 +- 2.4, six directions -0.1 +-
0.1); after stage 2 alone it held in fewer directions (-0.3 +- 0.1). Since 2026-12-25, nineteenth
session; before, every candidate ran all of stage 3."""

KeypointRule = Callable[[GraspObject, SampledMaps, int], Any]
"""``rule(obj, maps, i)``: the keypoint selection of grasp ``i`` of ``maps``, or None when its maps
give no keypoint. A rule may also have ``many(obj, maps, rows)``, the selections of several grasps
at once (``judge_rows``)."""


class ForceKeypointRule:
    """The full method's rule: ``keypoints.select_keypoints`` on a grasp's contact, part and force
    maps, gravity ``gravity_mps2 (3,)`` m/s^2 (canonical frame); None without a contact point.
    ``many`` judges several grasps in one ``keypoints.select_keypoints_many``, the same selections
    bit for bit in a fraction of the time."""

    def __init__(self, gravity_mps2: np.ndarray) -> None:
        self.gravity_mps2 = np.asarray(gravity_mps2, dtype=np.float64)

    def __call__(self, obj: GraspObject, maps: SampledMaps, i: int) -> Any:
        return self.many(obj, maps, [i])[0]

    def many(self, obj: GraspObject, maps: SampledMaps, rows: Sequence[int]) -> list[Any]:
        """The selections of grasps ``rows`` of ``maps`` (None for a grasp without keypoints)."""
        from forcegrasp.model.keypoints import select_keypoints_many

        if maps.force is None:
            raise ValueError("the maps carry no force (a generator without the force branch)")
        sels = select_keypoints_many(
            obj.points,
            obj.normals,
            [(maps.contact[i], maps.part[i], maps.force[i]) for i in rows],
            gravity_mps2=self.gravity_mps2,
        )
        return [kp if len(kp.parts) else None for kp in sels]


def force_keypoints(gravity_mps2: np.ndarray) -> KeypointRule:
    """The full method's rule (``ForceKeypointRule``) for gravity ``gravity_mps2 (3,)`` m/s^2."""
    return ForceKeypointRule(gravity_mps2)


JUDGE_CHUNK_DRAWS = 32
"""``judge_rows`` hands a batched rule at most this many draws at a time (and reports progress
after each chunk)."""


def judge_rows(
    obj: GraspObject,
    maps: SampledMaps,
    rows: Sequence[int],
    rule: KeypointRule,
    progress: Progress | None = None,
) -> list[Any]:
    """``rule(obj, maps, r)`` for every row of ``rows``, in order: through the rule's ``many`` in
    chunks of ``JUDGE_CHUNK_DRAWS`` where it has one, else one row at a time. ``progress`` gets the
    share of rows judged."""
    many = getattr(rule, "many", None)
    rows = list(rows)
    step = JUDGE_CHUNK_DRAWS if many is not None else 1
    out: list[Any] = []
    for a in range(0, len(rows), step):
        chunk = rows[a : a + step]
        out.extend(many(obj, maps, chunk) if many is not None else [rule(obj, maps, chunk[0])])
        if progress is not None:
            progress(len(out) / len(rows))
    return out


def keypoints_by_rule(obj: GraspObject, maps: SampledMaps, rule: KeypointRule) -> list[Any]:
    """One keypoint selection per grasp of ``maps`` by ``rule``, with no redraw.

    Raises ``NoContactPredicted`` when a grasp's maps give no keypoint (no point above the contact
    threshold), naming the largest contact likelihood the generator predicted."""
    kps = []
    for i in range(maps.contact.shape[0]):
        kp = rule(obj, maps, i)
        if kp is None:
            raise NoContactPredicted.for_grasp(i, maps.contact[i])
        kps.append(kp)
    return kps


def keypoints_for_maps(obj: GraspObject, maps: SampledMaps, gravity_mps2: np.ndarray) -> list[Any]:
    """``keypoints_by_rule`` with the full method's rule; ``gravity_mps2 (3,)`` the acceleration,
    m/s^2, canonical frame."""
    return keypoints_by_rule(obj, maps, force_keypoints(gravity_mps2))


def draw_energy(kp: Any) -> float:
    """The stability energy a draw's keypoint selection ``kp`` is ranked by (NaN, from the
    force-free rule, counts as 0)."""
    e = float(kp.energy)
    return 0.0 if np.isnan(e) else e


def least_energy_draws(kps: Iterable[Any], keep: int, tie_tol: float = 1e-9) -> list[int]:
    """The indices of up to ``keep`` keypoint selections of least stability energy among ``kps``
    (one per draw of the same grasp; None for a draw without keypoints, never chosen), least first.
    The first is ``least_energy_draw``'s choice; the rest follow by energy, energies within
    ``tie_tol`` of zero counting as zero and ties in draw order. ``kps`` is read in order and no
    further than the ``keep``-th draw of energy <= ``tie_tol``, since no later draw can beat those
    (energies are >= 0), so a lazy iterable is judged no further than needed. Empty when every
    entry is None. A selection whose energy is NaN (the force-free rule computes none) counts as
    0, so such draws are taken in draw order."""
    if keep < 1:
        raise ValueError(f"keep must be >= 1, got {keep}")
    energy: dict[int, float] = {}
    held = 0  # draws so far of energy <= tie_tol
    for i, kp in enumerate(kps):
        if kp is None:
            continue
        energy[i] = draw_energy(kp)
        held += energy[i] <= tie_tol
        if held >= keep:
            break
    if not energy:
        return []
    first = None
    for i, e in energy.items():  # the first within tie_tol of the least
        if first is None or e < energy[first] - tie_tol:
            first = i
    assert first is not None
    rest = sorted(
        (i for i in energy if i != first),
        key=lambda i: (0.0 if energy[i] <= tie_tol else energy[i], i),
    )
    return [first, *rest][:keep]


def least_energy_draw(kps: Iterable[Any], tie_tol: float = 1e-9) -> int:
    """The index of the keypoint selection of least stability energy among ``kps`` (one per draw
    of the same grasp; None for a draw without keypoints, never chosen); ties (within
    ``tie_tol``) go to the first. ``kps`` is read in order and no further than the first draw of
    energy <= ``tie_tol`` (``least_energy_draws``). Raises ``ValueError`` when every entry is None."""
    rows = least_energy_draws(kps, 1, tie_tol)
    if not rows:
        raise ValueError("no draw has keypoints")
    return rows[0]


def check_candidates(candidates: int) -> int:
    """``candidates`` as an int; ``ValueError`` below 1."""
    k = int(candidates)
    if k < 1:
        raise ValueError(f"candidates must be >= 1, got {k}")
    return k


def draws_per_grasp_or_default(draws_per_grasp: int | None) -> int:
    """``draws_per_grasp``, or ``DRAWS_PER_GRASP`` when None; ``ValueError`` below 1."""
    k = DRAWS_PER_GRASP if draws_per_grasp is None else int(draws_per_grasp)
    if k < 1:
        raise ValueError(f"draws_per_grasp must be >= 1, got {k}")
    return k


def redraw_seed(seed: int, round_: int) -> int:
    """The sampling seed of redraw round ``round_`` (1, 2, ...) of a request seeded ``seed``."""
    return zlib.crc32(f"{int(seed)}:redraw:{int(round_)}".encode())


def select_draws(maps: SampledMaps, rows: Sequence[int]) -> SampledMaps:
    """The grasps ``rows`` of ``maps``, in that order (every map follows)."""
    idx = np.asarray(rows, dtype=np.int64)

    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[idx]

    return SampledMaps(
        contact=maps.contact[idx],
        part=maps.part[idx],
        force=pick(maps.force),
        force_expected=pick(maps.force_expected),
    )


def _with_rows(maps: SampledMaps, rows: list[int], new: SampledMaps) -> SampledMaps:
    """``maps`` with its grasps ``rows`` replaced by the grasps of ``new`` (``len(rows)`` of them)."""
    contact, part = maps.contact.copy(), maps.part.copy()
    contact[rows], part[rows] = new.contact, new.part
    force = expected = None
    if maps.force is not None and new.force is not None:
        force = maps.force.copy()
        force[rows] = new.force
    if maps.force_expected is not None and new.force_expected is not None:
        expected = maps.force_expected.copy()
        expected[rows] = new.force_expected
    return SampledMaps(contact=contact, part=part, force=force, force_expected=expected)


def draw_with_keypoints(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity_mps2: np.ndarray,
    seed: int,
    rule: KeypointRule,
    prepare: Callable[[SampledMaps], SampledMaps] | None = None,
    rounds: int = REDRAW_ROUNDS,
    draws_per_grasp: int = 1,
    progress: Progress | None = None,
) -> tuple[SampledMaps, list[Any]]:
    """``n`` grasps' maps (``sample_maps``, then ``prepare`` when given) and their keypoints by
    ``rule``. A grasp whose maps give no keypoint is drawn again (seed ``redraw_seed(seed, r)`` in
    round ``r``), up to ``rounds`` times, so that one empty draw does not fail the request; the
    other grasps keep their first draw. Raises ``NoContactPredicted`` for a grasp still empty after
    the last round.

    ``draws_per_grasp`` K > 1: ``n K`` draws, and grasp ``i`` keeps the draw of least keypoint
    stability energy among draws ``i K .. i K + K - 1`` (``candidate_draws`` with one candidate);
    the rule must give keypoints with an ``energy`` (the force rules). ``progress`` gets the share
    of grasps whose keypoints are chosen."""
    if draws_per_grasp < 1:
        raise ValueError(f"draws_per_grasp must be >= 1, got {draws_per_grasp}")
    if draws_per_grasp > 1:
        maps, kps, _ = candidate_draws(
            model, bins, obj, n, gravity_mps2, seed, rule, prepare, rounds, draws_per_grasp, 1,
            progress=progress,
        )  # fmt: skip
        return maps, kps

    def draw(k: int, s: int) -> SampledMaps:
        m = sample_maps(model, bins, obj, k, gravity_mps2, s)
        return prepare(m) if prepare is not None else m

    maps = draw(n, seed)
    kps = judge_rows(obj, maps, range(n), rule, progress)
    for r in range(1, rounds + 1):
        empty = [i for i, kp in enumerate(kps) if kp is None]
        if not empty:
            break
        new = draw(len(empty), redraw_seed(seed, r))
        maps = _with_rows(maps, empty, new)
        for i, kp in zip(empty, judge_rows(obj, maps, empty, rule), strict=True):
            kps[i] = kp
    for i, kp in enumerate(kps):
        if kp is None:
            raise NoContactPredicted.for_grasp(i, maps.contact[i], rounds)
    return maps, kps


def candidate_draws(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity_mps2: np.ndarray,
    seed: int,
    rule: KeypointRule,
    prepare: Callable[[SampledMaps], SampledMaps] | None = None,
    rounds: int = REDRAW_ROUNDS,
    draws_per_grasp: int = DRAWS_PER_GRASP,
    candidates: int = 1,
    progress: Progress | None = None,
) -> tuple[SampledMaps, list[Any], list[int]]:
    """Up to ``candidates`` draws per grasp for ``n`` grasps: ``n K`` draws (``K =
    draws_per_grasp``, seed ``seed``), and for grasp ``i`` the ``candidates`` of least keypoint
    stability energy among draws ``i K .. i K + K - 1`` (``least_energy_draws``; the first is the
    least, fewer when fewer draws give keypoints). A grasp with no keypoint in any of its K draws
    gets one fresh draw, with the redraw rounds of ``draw_with_keypoints``.

    Returns ``(maps, keypoints, owner)``: the candidates' maps and keypoint selections, C rows,
    grouped by grasp and least energy first within a group, and ``owner`` (C,) the grasp of each
    row (0 .. n - 1, non-decreasing). ``progress`` gets the share of grasps judged."""
    if draws_per_grasp < 1 or candidates < 1:
        raise ValueError(
            f"draws_per_grasp and candidates must be >= 1, got {draws_per_grasp}, {candidates}"
        )
    pool = sample_maps(model, bins, obj, n * draws_per_grasp, gravity_mps2, seed)
    pool = prepare(pool) if prepare is not None else pool
    ranked = ranked_draws(pool, n, draws_per_grasp, obj, rule, candidates, progress)
    rows: list[int] = []
    kps: list[Any] = []
    owner: list[int] = []
    for i, group in enumerate(ranked):
        for r, kp in group or [(i * draws_per_grasp, None)]:  # an empty grasp: one row, redrawn
            rows.append(r)
            kps.append(kp)
            owner.append(i)
    maps = select_draws(pool, rows)
    empty = [j for j, kp in enumerate(kps) if kp is None]
    if empty:
        new, new_kps = draw_with_keypoints(
            model, bins, obj, len(empty), gravity_mps2, redraw_seed(seed, 1), rule, prepare, rounds
        )
        maps = _with_rows(maps, empty, new)
        for j, kp in zip(empty, new_kps, strict=True):
            kps[j] = kp
    return maps, kps, owner


def ranked_draws(
    pool: SampledMaps,
    n: int,
    k: int,
    obj: GraspObject,
    rule: KeypointRule,
    keep: int = 1,
    progress: Progress | None = None,
) -> list[list[tuple[int, Any]]]:
    """For each grasp ``i`` of ``n``, up to ``keep`` draws among ``i k .. i k + k - 1`` of ``pool``
    whose keypoints by ``rule`` have the least energy (``least_energy_draws``, which stops once
    ``keep`` draws hold), least first, as ``(row of pool, keypoints)`` pairs; an empty list for a
    grasp with no keypoint in any of its ``k`` draws. ``progress`` gets the share of grasps done.

    A rule with ``many`` (``judge_rows``) judges the grasps' draws in waves, draw ``j`` of every
    grasp that still needs one in wave ``j``; the draws judged and the choices are those of the
    grasp-by-grasp order."""
    if getattr(rule, "many", None) is not None:
        return _ranked_draws_in_waves(pool, n, k, obj, rule, keep, progress)
    out: list[list[tuple[int, Any]]] = []
    for i in range(n):
        judged: list[Any] = []

        def block(i: int = i, judged: list[Any] = judged) -> Iterator[Any]:
            for d in range(i * k, (i + 1) * k):
                judged.append(rule(obj, pool, d))
                yield judged[-1]

        out.append([(i * k + j, judged[j]) for j in least_energy_draws(block(), keep)])
        if progress is not None:
            progress((i + 1) / n)
    return out


def _ranked_draws_in_waves(
    pool: SampledMaps,
    n: int,
    k: int,
    obj: GraspObject,
    rule: KeypointRule,
    keep: int,
    progress: Progress | None,
    tie_tol: float = 1e-9,
) -> list[list[tuple[int, Any]]]:
    """``ranked_draws`` for a rule with ``many``: wave ``j`` judges draw ``j`` of every grasp with
    fewer than ``keep`` draws of energy <= ``tie_tol`` so far, in one ``judge_rows``, so the draws
    judged are those ``least_energy_draws`` reads one grasp at a time. ``progress`` gets the share
    of waves done."""
    judged: list[list[Any]] = [[] for _ in range(n)]
    held = [0] * n
    for j in range(k):
        open_ = [i for i in range(n) if held[i] < keep]
        if not open_:
            break
        for i, kp in zip(
            open_, judge_rows(obj, pool, [i * k + j for i in open_], rule), strict=True
        ):
            judged[i].append(kp)
            held[i] += kp is not None and draw_energy(kp) <= tie_tol
        if progress is not None:
            progress((j + 1) / k)
    if progress is not None:
        progress(1.0)
    return [
        [(i * k + d, judged[i][d]) for d in least_energy_draws(judged[i], keep, tie_tol)]
        for i in range(n)
    ]


def least_energy_of_draws(
    pool: SampledMaps, n: int, k: int, obj: GraspObject, rule: KeypointRule
) -> tuple[list[int | None], list[Any]]:
    """For each grasp ``i`` of ``n``, the draw among ``i k .. i k + k - 1`` of ``pool`` whose
    keypoints by ``rule`` have the least energy (``ranked_draws`` with ``keep`` 1), and those
    keypoints. Both are None for a grasp with no keypoint in any of its ``k`` draws. Returns
    ``(rows, keypoints)``, ``n`` each; rows index ``pool``."""
    ranked = ranked_draws(pool, n, k, obj, rule)
    rows: list[int | None] = [g[0][0] if g else None for g in ranked]
    return rows, [g[0][1] if g else None for g in ranked]


def least_direction_energy(
    obj: GraspObject,
    hand: Any,
    owner: Sequence[int],
    directions: np.ndarray | None = None,
    progress: Progress | None = None,
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """For each grasp, the row of ``hand`` (a ``HandOutput`` of C candidates, ``owner`` (C,) their
    grasps, non-decreasing) whose contacts hold best under gravity from many directions: the least
    summed force-closure QP energy over ``directions`` (``optimize.assess.direction_energies``,
    default ``ranking_directions()``), ties to the first. A candidate whose deepest hand vertex
    lies ``RANKING_MAX_DEPTH_MM`` or more inside the object (exact distance) comes after every
    shallower one of its grasp: a hand sunk into the object touches it all round and so holds
    in the QP, but it fails the distinction test's depth limit. Returns the rows (one per grasp,
    in grasp order), every candidate's summed energy (C,), (m/s^2)^2, and its depth (C,), mm."""
    from forcegrasp.model.objects.sdf import exact_sdf
    from forcegrasp.model.optimize.assess import direction_energies

    total = direction_energies(obj, hand, directions, progress=progress).sum(axis=1)
    verts = hand.vertices.detach().double().cpu().numpy()
    depth_mm = (
        np.maximum(0.0, -exact_sdf(obj, verts).min(axis=-1)) * 1000.0 if len(verts) else np.zeros(0)
    )
    own = np.asarray(owner, dtype=np.int64)
    rows = []
    for i in range(int(own.max()) + 1 if len(own) else 0):
        cand = np.flatnonzero(own == i)
        deep = depth_mm[cand] >= RANKING_MAX_DEPTH_MM
        rows.append(int(cand[np.lexsort((total[cand], deep))[0]]))
    return rows, total, depth_mm


def force_aware_grasps(
    model: ForceAwareGenerator,
    bins: ForceBins,
    obj: GraspObject,
    n: int,
    gravity: np.ndarray,
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
    draws_per_grasp: int = 1,
    candidates: int = 1,
    prepare: Callable[[SampledMaps], SampledMaps] | None = None,
    rule: KeypointRule | None = None,
    progress: Progress | None = None,
) -> tuple[SampledMaps, list[Any], Any]:
    """Maps, keypoint selections and the optimiser's result for ``n`` grasps (canonical frame);
    ``gravity`` (3,) a direction (any length: 9.81 m/s^2 along it). Empty draws are drawn again,
    and with ``draws_per_grasp`` K > 1 each grasp keeps the least-energy of K draws
    (``draw_with_keypoints``). ``prepare`` changes the maps before keypoint selection (the
    ``avg-force`` ablation's mean force).

    ``candidates`` > 1 (with K > 1; ignored at K = 1): up to that many least-energy draws per
    grasp are optimised in one batch (``candidate_draws``); after ``RANKING_AFTER_STEPS`` steps of
    stage 3 each grasp keeps the one whose hand holds best under many gravity directions,
    shallower than ``RANKING_MAX_DEPTH_MM`` first (``least_direction_energy``), and only the kept
    ones finish stage 3. The kept hand's summed QP energy and its depth at that point are added to
    the result's losses as ``direction_qp_energy`` and ``ranking_depth_mm``. ``rule`` chooses the
    keypoints (default ``force_keypoints``; the ``no-force`` ablation's has no energy, so its
    candidates are its first draws with keypoints).

    ``progress`` is called with the share done as the work goes (the draws and keypoints take the
    first ``PROGRESS_DRAWS``, the optimiser's steps most of the rest, the ranking the last
    ``PROGRESS_RANKING``); an exception it raises stops the work (a cancelled job)."""
    from forcegrasp.model.optimize.config import generator_optim_config
    from forcegrasp.model.optimize.optimizer import Prune

    g_mps2 = gravity_from_direction(gravity)
    rule = force_keypoints(g_mps2) if rule is None else rule
    optim_config = generator_optim_config() if optim_config is None else optim_config
    on_draws = progress_span(progress, 0.0, PROGRESS_DRAWS)
    if not (candidates > 1 and draws_per_grasp > 1):
        maps, kps = draw_with_keypoints(
            model, bins, obj, n, g_mps2, seed, rule, prepare, draws_per_grasp=draws_per_grasp,
            progress=on_draws,
        )  # fmt: skip
        on_optimise = progress_span(progress, PROGRESS_DRAWS, 1.0)
        return maps, kps, optimise_on_maps(obj, maps, kps, seed, layer, optim_config, on_optimise)
    maps, kps, owner = candidate_draws(
        model, bins, obj, n, g_mps2, seed, rule, prepare, REDRAW_ROUNDS, draws_per_grasp, candidates,
        progress=on_draws,
    )  # fmt: skip
    after = min(RANKING_AFTER_STEPS, optim_config.stage3_steps)
    shares = _RankedProgress(progress, optim_config, after)
    ranking: dict[str, Any] = {}

    def choose(hand: Any) -> list[int]:
        rows, total, depth_mm = least_direction_energy(obj, hand, owner, progress=shares.ranking)
        ranking.update(rows=rows, total=total, depth_mm=depth_mm)
        shares.ranked = True
        return rows

    res = optimise_on_maps(
        obj, maps, kps, seed, layer, optim_config, shares.optimise, prune=Prune(after, choose)
    )
    rows = ranking["rows"]
    res.losses["direction_qp_energy"] = ranking["total"][rows]
    res.losses["ranking_depth_mm"] = ranking["depth_mm"][rows]
    return select_draws(maps, rows), [kps[r] for r in rows], res


class _RankedProgress:
    """The progress of a ranked ``force_aware_grasps`` after the draws' share: the optimiser's
    steps up to the ranking (stage-3 step ``after``), the ranking's ``PROGRESS_RANKING``, then the
    optimiser's remaining steps. ``optimise`` and ``ranking`` are None without ``progress``."""

    def __init__(self, progress: Progress | None, cfg: Any, after: int) -> None:
        self.ranked = False
        total = max(1, cfg.stage2_steps + cfg.stage3_steps)
        self.span = 1.0 - PROGRESS_DRAWS - PROGRESS_RANKING
        self.at = PROGRESS_DRAWS + self.span * (cfg.stage2_steps + after) / total
        self.report = progress
        self.optimise = None if progress is None else self._optimise
        self.ranking = None if progress is None else self._ranking

    def _optimise(self, f: float) -> None:
        assert self.report is not None
        share = PROGRESS_DRAWS + self.span * f + (PROGRESS_RANKING if self.ranked else 0.0)
        self.report(1.0 if f >= 1.0 and self.ranked else min(share, 1.0))

    def _ranking(self, f: float) -> None:
        assert self.report is not None
        self.report(min(self.at + PROGRESS_RANKING * f, 1.0))


def optimise_on_maps(
    obj: GraspObject,
    maps: SampledMaps,
    kps: list[Any],
    seed: int,
    layer: Any = None,
    optim_config: Any = None,
    progress: Progress | None = None,
    prune: Any = None,
) -> Any:
    """The keypoint-guided optimiser on B grasps' maps and keypoint selections (one per grasp), with
    ``optimize.config.generator_optim_config()`` unless ``optim_config`` is given. Maps without
    force (``maps.force`` None) go in with zero force (the optimiser's losses do not read the force
    map; the keypoints carry what forces there are)."""
    from forcegrasp.model.optimize import optimize_grasp
    from forcegrasp.model.optimize.config import generator_optim_config

    if optim_config is None:
        optim_config = generator_optim_config()
    b = maps.contact.shape[0]
    force = maps.force if maps.force is not None else np.zeros_like(maps.contact)
    per_grasp = [(maps.contact[i], maps.part[i], force[i]) for i in range(b)]
    return optimize_grasp(
        obj, per_grasp, kps, layer=layer, batch_size=b, seed=seed, config=optim_config,
        progress=progress, prune=prune,
    )  # fmt: skip
