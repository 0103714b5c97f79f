"""Keypoint selection: the paper's "Keypoint-Guided Stable Pose Optimization" (its first half).

From force-aware maps on the object samples (contact ``C``, part ``P``, force ``F``):

1. Contact points: samples with ``C > contact_threshold``. Default 0.11, the protocol's
   force-spreading threshold: every point that can carry a label force is considered, so a labelled
   map's whole force reaches the keypoints (0.22, the bin-fitting threshold, would drop the force
   spread on points 4.5-9 mm from the hand).
2. Per hand part ``h``: agglomerative clustering of its contact points (average linkage, distance
   ``|x_i - x_j| + 0.1 (1 - n_i . n_j)``, cut at 0.08; the authors' settings). Clusters keep a slim
   object's two sides apart, so a keypoint never lands between them, inside the object.
3. Per cluster ``c``: the paper aggregates "the supportive forces and contact points via force-
   weighted average". Here: the contact centre ``p_c = sum F_i x_i / sum F_i`` (force-weighted
   average), normal ``n_c = normalise(sum F_i n_i)``, and the force ``F_c = sum_i F_i`` (the
   cluster's total supportive force). A force-weighted AVERAGE of the forces themselves
   (``sum F_i^2 / sum F_i``) would be a per-point force density: with labels spread evenly over
   ``|A_j|`` points it shrinks with the sampling density and could never hold the object, which is
   not what a keypoint stands for. Clusters without force use unweighted means.
4. Cluster choice (eq. ``cluster_select``), part by part in decreasing order of total part force:
   the cluster with the least stability energy together with the other contact parts; a part
   already visited is represented by its chosen cluster, a part not yet visited by all of its
   clusters (each aggregated): the paper leaves the latter open.
5. Combination (eq. ``H_0``): among all ``n_kp``-subsets of the contact parts (default 3), the one
   with the least energy; ties (within ``tie_tol``, e.g. several combinations holding the object,
   E = 0) go to the larger total force, then to the lexicographically first. Fewer contact parts
   than ``n_kp``: all of them. None: an empty selection (energy ``|g|^2``).
6. Targets ``q = p + r n`` with ``r = 5 mm`` (roughly a finger's radius).

The predicted forces steer both choices (the authors' code overwrote every part force with
11.374 N before choosing the combination; not repeated here).

Energies: ``forcegrasp.model.stability`` with mass 1 kg, mu = 1, and the moment of inertia of the
object, ``0.4 m max_i |x_i - com|^2`` over ALL object samples (the paper's definition with its ``n``
sample points), the same for every candidate.
"""

from __future__ import annotations

import itertools
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcegrasp.model.contact import ContactMaps
from forcegrasp.model.gravity import check_gravity_mps2
from forcegrasp.model.stability import GRAVITY, default_inertia, stability_energies_of_calls

NUM_PARTS = 16
CONTACT_THRESHOLD = 0.11
CLUSTER_DISTANCE = 0.08
CLUSTER_NORMAL_WEIGHT = 0.1
TARGET_OFFSET_M = 0.005


@dataclass(frozen=True)
class ClusterCandidate:
    """One cluster of one part's contact points, aggregated.

    Attributes:
        part: hand part 0..15.
        centre: (3,) force-weighted contact centre, metres.
        normal: (3,) unit outward normal (force-weighted).
        force: total normal force of the cluster, newtons.
        point_ids: (K,) indices of its object samples.
        energy: stability energy of this cluster with the other parts when the part was visited.
    """

    part: int
    centre: np.ndarray
    normal: np.ndarray
    force: float
    point_ids: np.ndarray
    energy: float = float("nan")


@dataclass(frozen=True)
class KeypointSelection:
    """The chosen keypoints and why.

    Attributes:
        parts: (k,) chosen hand parts (k = min(n_kp, number of contact parts)), ascending.
        centres: (k, 3) contact centres on the object, metres.
        normals: (k, 3) unit outward object normals at them.
        targets: (k, 3) ``centres + offset_m * normals``: where the hand part should be, metres.
        forces: (k,) aggregated normal forces, newtons.
        energy: stability energy of the chosen combination.
        contact_parts: (H,) all parts in contact, ascending.
        part_centres, part_normals, part_forces: (H, 3), (H, 3), (H,) each contact part's chosen
            cluster, in ``contact_parts`` order.
        candidates: part -> its clusters (with their selection energies); ``chosen_cluster`` maps a
            part to the index of its chosen cluster.
        combinations: (M, k) every evaluated combination of parts; ``combination_energies`` (M,).
        visit_order: the order the parts were visited in the cluster choice.
    """

    parts: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    targets: np.ndarray
    forces: np.ndarray
    energy: float
    contact_parts: np.ndarray
    part_centres: np.ndarray
    part_normals: np.ndarray
    part_forces: np.ndarray
    candidates: dict[int, list[ClusterCandidate]] = field(default_factory=dict)
    chosen_cluster: dict[int, int] = field(default_factory=dict)
    combinations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    combination_energies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    visit_order: tuple[int, ...] = ()

    @property
    def n_keypoints(self) -> int:
        return int(self.parts.shape[0])


def cluster_points(
    points: np.ndarray,
    normals: np.ndarray,
    threshold: float = CLUSTER_DISTANCE,
    normal_weight: float = CLUSTER_NORMAL_WEIGHT,
) -> np.ndarray:
    """Average-linkage agglomerative clusters of surface points.

    Distance ``|x_i - x_j| + normal_weight (1 - n_i . n_j)`` (metres + unitless, as the authors),
    clusters cut at ``threshold``.

    Args:
        points: (K, 3) metres. normals: (K, 3) unit.
    Returns:
        (K,) cluster labels 0..C-1, numbered by first appearance.
    """
    k = points.shape[0]
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    if k == 1:
        return np.zeros(1, dtype=np.int64)
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import pdist

    # condensed pairwise distances (the upper triangle only: no (K, K, 3) temporary); for unit
    # normals 1 - cosine distance is n_i . n_j
    cos = np.clip(1.0 - pdist(normals, "cosine"), -1.0, 1.0)
    z = linkage(pdist(points) + normal_weight * (1.0 - cos), method="average")
    raw = fcluster(z, t=threshold, criterion="distance")
    _, first, inv = np.unique(raw, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inv].astype(np.int64)


def aggregate_cluster(
    points: np.ndarray, normals: np.ndarray, forces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Force-weighted centre (3,), unit normal (3,) and total force (newtons) of one cluster.

    Args: points (K, 3) metres; normals (K, 3) unit; forces (K,) newtons >= 0 (K >= 1).
    """
    total = float(forces.sum())
    w = forces / total if total > 0 else np.full(len(forces), 1.0 / len(forces))
    centre = w @ points
    n = w @ normals
    nn = np.linalg.norm(n)
    if nn < 1e-12:  # opposite normals cancel (cannot happen after clustering); keep the heaviest
        n = normals[int(np.argmax(forces))]
        nn = np.linalg.norm(n)
    return centre, n / nn, total


def _check_maps(
    points: np.ndarray,
    normals: np.ndarray,
    contact: np.ndarray,
    part: np.ndarray,
    force: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    c = np.asarray(contact, dtype=np.float64).reshape(-1)
    p = np.asarray(part).reshape(-1)
    f = np.asarray(force, dtype=np.float64).reshape(-1)
    npts = x.shape[0]
    if x.shape != (npts, 3) or n.shape != (npts, 3):
        raise ValueError(f"points and normals must be (N, 3), got {x.shape} and {n.shape}")
    if c.shape != (npts,) or p.shape != (npts,) or f.shape != (npts,):
        raise ValueError("contact, part and force must be (N,) like the points")
    if not (np.isfinite(x).all() and np.isfinite(n).all() and np.isfinite(c).all()):
        raise ValueError("points, normals and contact must be finite")
    if not np.isfinite(f).all() or (f < 0).any():
        raise ValueError("forces must be finite and >= 0 (newtons)")
    p = p.astype(np.int64)
    if ((p < 0) | (p >= NUM_PARTS)).any():
        raise ValueError("part ids must be in 0..15")
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    if (nn < 1e-9).any():
        raise ValueError("normals must be non-zero")
    return x, n / nn, c, p, f


def select_keypoints(
    points: np.ndarray,
    normals: np.ndarray,
    contact: np.ndarray,
    part: np.ndarray,
    force: np.ndarray,
    n_kp: int = 3,
    contact_threshold: float = CONTACT_THRESHOLD,
    offset_m: float = TARGET_OFFSET_M,
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | None = None,
    cluster_distance: float = CLUSTER_DISTANCE,
    normal_weight: float = CLUSTER_NORMAL_WEIGHT,
    tie_tol: float = 1e-9,
    allow_weak_gravity: bool = False,
) -> KeypointSelection:
    """Choose the ``n_kp`` hand parts, contact centres and targets that best hold the object.

    See the module docstring for the rules.

    Args:
        points: (N, 3) object samples, metres (object frame). normals: (N, 3) unit outward.
        contact: (N,) contact likelihood. part: (N,) hand part 0..15. force: (N,) newtons >= 0.
        n_kp: number of keypoints (3 in the paper).
        contact_threshold: likelihood above which a sample is a contact point.
        offset_m: target offset along the normal (the paper's r = 5 mm).
        com, gravity_mps2, mu, mass: the physics of ``stability_energy`` (metres, m/s^2, -, kg);
            ``gravity_mps2`` is an acceleration (under 2 m/s^2 only with ``allow_weak_gravity``).
        inertia: kg m^2; None: ``0.4 mass max |x_i - com|^2`` over all N samples.
        cluster_distance, normal_weight: the clustering's cut and normal term.
        tie_tol: energies within this of the least count as ties.
    Returns:
        ``KeypointSelection``.
    """
    return select_keypoints_many(
        points, normals, [(contact, part, force)], n_kp, contact_threshold, offset_m, com,
        gravity_mps2, mu, mass, inertia, cluster_distance, normal_weight, tie_tol,
        allow_weak_gravity,
    )[0]  # fmt: skip


def select_keypoints_many(
    points: np.ndarray,
    normals: np.ndarray,
    maps: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    n_kp: int = 3,
    contact_threshold: float = CONTACT_THRESHOLD,
    offset_m: float = TARGET_OFFSET_M,
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    gravity_mps2: Sequence[float] | np.ndarray = GRAVITY,
    mu: float = 1.0,
    mass: float = 1.0,
    inertia: float | None = None,
    cluster_distance: float = CLUSTER_DISTANCE,
    normal_weight: float = CLUSTER_NORMAL_WEIGHT,
    tie_tol: float = 1e-9,
    allow_weak_gravity: bool = False,
) -> list[KeypointSelection]:
    """``select_keypoints`` on several sets of maps of the same object: ``maps`` a list of
    ``(contact (N,), part (N,), force (N,))``, the other arguments as there. The selections run in
    step, and each round's stability energies of all of them are solved together
    (``stability.stability_energies_of_calls``), so the result is the list of ``select_keypoints``
    results, bit for bit, in a fraction of the time. An invalid map raises before any work."""
    if n_kp < 1:
        raise ValueError(f"n_kp must be >= 1, got {n_kp}")
    checked = [_check_maps(points, normals, c, p, f) for c, p, f in maps]
    physics = _Physics.of(points, com, gravity_mps2, mu, mass, inertia, allow_weak_gravity)
    steps = [
        _selection_steps(
            *arrays,
            physics.gravity_mps2,
            n_kp,
            contact_threshold,
            offset_m,
            cluster_distance,
            normal_weight,
            tie_tol,
        )  # fmt: skip
        for arrays in checked
    ]
    return _run_lockstep(steps, physics)


Problem = tuple[np.ndarray, np.ndarray, np.ndarray]
"""A stability problem: contact points (K, 3) metres, unit normals (K, 3), forces (K,) newtons."""


@dataclass(frozen=True)
class _Physics:
    """The physics shared by a selection's stability energies (``stability_energy``'s arguments)."""

    com: np.ndarray
    gravity_mps2: np.ndarray
    mu: float
    mass: float
    inertia: float

    @classmethod
    def of(
        cls,
        points: np.ndarray,
        com: Sequence[float] | np.ndarray,
        gravity_mps2: Sequence[float] | np.ndarray,
        mu: float,
        mass: float,
        inertia: float | None,
        allow_weak_gravity: bool,
    ) -> _Physics:
        """Checked arguments; ``inertia`` None: ``0.4 mass max |x_i - com|^2`` over ``points``."""
        com_ = np.asarray(com, dtype=np.float64).reshape(3)
        check_gravity_mps2(gravity_mps2, allow_weak=allow_weak_gravity)
        g = np.asarray(gravity_mps2, dtype=np.float64).reshape(3)
        if inertia is None:
            x = np.asarray(points, dtype=np.float64)
            inertia_ = float(default_inertia(x, com_, mass)) if len(x) else 0.0
            inertia_ = inertia_ if inertia_ > 0 else 1.0
        else:
            inertia_ = float(inertia)
        return cls(com_, g, float(mu), float(mass), inertia_)


def _run_lockstep(
    steps: list[Generator[list[Problem], np.ndarray, KeypointSelection]], physics: _Physics
) -> list[KeypointSelection]:
    """Drive selections (``_selection_steps``) together: each round, the energies every pending one
    asks for are solved in one ``stability_energies_of_calls``."""
    out: list[KeypointSelection | None] = [None] * len(steps)
    pending: dict[int, list[Problem]] = {}

    def advance(i: int, energies: np.ndarray | None) -> None:
        try:
            pending[i] = next(steps[i]) if energies is None else steps[i].send(energies)
        except StopIteration as done:
            out[i] = done.value
            pending.pop(i, None)

    for i in range(len(steps)):
        advance(i, None)
    while pending:
        ids = list(pending)
        energies = stability_energies_of_calls(
            [pending[i] for i in ids],
            com=physics.com,
            gravity_mps2=physics.gravity_mps2,
            mu=physics.mu,
            mass=physics.mass,
            inertia=physics.inertia,
            allow_weak_gravity=True,
        )
        for i, e in zip(ids, energies, strict=True):
            advance(i, e)
    assert all(sel is not None for sel in out)
    return out  # type: ignore[return-value]


def _selection_steps(
    x: np.ndarray,
    n: np.ndarray,
    c: np.ndarray,
    p: np.ndarray,
    f: np.ndarray,
    g: np.ndarray,
    n_kp: int,
    contact_threshold: float,
    offset_m: float,
    cluster_distance: float,
    normal_weight: float,
    tie_tol: float,
) -> Generator[list[Problem], np.ndarray, KeypointSelection]:
    """The selection of ``select_keypoints`` on checked maps, as a generator: it yields each list of
    stability problems whose energies it needs and is sent their energies (K,) back; it returns the
    ``KeypointSelection``."""
    in_contact = c > contact_threshold
    contact_parts = np.unique(p[in_contact])
    candidates: dict[int, list[ClusterCandidate]] = {}
    for h in contact_parts:
        ids = np.nonzero(in_contact & (p == h))[0]
        labels = cluster_points(x[ids], n[ids], cluster_distance, normal_weight)
        cands = []
        for lab in range(int(labels.max()) + 1):
            sel = ids[labels == lab]
            centre, normal, total = aggregate_cluster(x[sel], n[sel], f[sel])
            cands.append(ClusterCandidate(int(h), centre, normal, total, sel))
        candidates[int(h)] = cands

    empty3 = np.zeros((0, 3))
    if len(contact_parts) == 0:
        return KeypointSelection(
            parts=np.zeros(0, dtype=np.int64), centres=empty3, normals=empty3, targets=empty3,
            forces=np.zeros(0), energy=float(g @ g), contact_parts=np.zeros(0, dtype=np.int64),
            part_centres=empty3, part_normals=empty3, part_forces=np.zeros(0),
        )  # fmt: skip

    # Cluster choice, eq. cluster_select: visit parts by decreasing total force.
    totals = {h: sum(cd.force for cd in cs) for h, cs in candidates.items()}
    order = sorted(candidates, key=lambda h: (-totals[h], h))
    chosen: dict[int, int] = {}
    for h in order:
        cands = candidates[h]
        context = _context(candidates, chosen, h)
        energies = yield [_problem([cd] + context) for cd in cands]
        best = _argmin_tie(energies, np.array([cd.force for cd in cands]), tie_tol)
        chosen[h] = best
        candidates[h] = [
            ClusterCandidate(cd.part, cd.centre, cd.normal, cd.force, cd.point_ids, float(e))
            for cd, e in zip(cands, energies, strict=True)
        ]

    parts_h = np.array(sorted(candidates), dtype=np.int64)
    reps = [candidates[int(h)][chosen[int(h)]] for h in parts_h]
    part_centres = np.array([r.centre for r in reps])
    part_normals = np.array([r.normal for r in reps])
    part_forces = np.array([r.force for r in reps])

    # Combination choice, eq. H_0.
    k = min(n_kp, len(parts_h))
    combos = np.array(list(itertools.combinations(range(len(parts_h)), k)), dtype=np.int64)
    combo_e = yield [(part_centres[cb], part_normals[cb], part_forces[cb]) for cb in combos]
    best = _argmin_tie(combo_e, part_forces[combos].sum(axis=1), tie_tol)
    cb = combos[best]
    return KeypointSelection(
        parts=parts_h[cb],
        centres=part_centres[cb],
        normals=part_normals[cb],
        targets=part_centres[cb] + offset_m * part_normals[cb],
        forces=part_forces[cb],
        energy=float(combo_e[best]),
        contact_parts=parts_h,
        part_centres=part_centres,
        part_normals=part_normals,
        part_forces=part_forces,
        candidates=candidates,
        chosen_cluster={int(h): chosen[int(h)] for h in parts_h},
        combinations=parts_h[combos],
        combination_energies=combo_e,
        visit_order=tuple(int(h) for h in order),
    )


def _context(
    candidates: dict[int, list[ClusterCandidate]], chosen: dict[int, int], h: int
) -> list[ClusterCandidate]:
    """The other parts: their chosen cluster if visited, else all their clusters."""
    out: list[ClusterCandidate] = []
    for o, cs in candidates.items():
        if o == h:
            continue
        out.extend([cs[chosen[o]]] if o in chosen else cs)
    return out


def _problem(cands: list[ClusterCandidate]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.array([cd.centre for cd in cands]).reshape(-1, 3),
        np.array([cd.normal for cd in cands]).reshape(-1, 3),
        np.array([cd.force for cd in cands], dtype=np.float64),
    )


def _argmin_tie(energies: np.ndarray, forces: np.ndarray, tol: float) -> int:
    """Index of the least energy; ties within ``tol`` go to the larger force, then the first."""
    e = np.asarray(energies)
    near = np.nonzero(e <= e.min() + tol)[0]
    return int(near[np.argmax(np.asarray(forces)[near])])


def select_keypoints_from_maps(
    maps: ContactMaps, points: np.ndarray, normals: np.ndarray, **kwargs: Any
) -> KeypointSelection:
    """``select_keypoints`` on a ``forcegrasp.model.contact.ContactMaps`` (its ``force`` must be set)."""
    if maps.force is None:
        raise ValueError("the maps carry no force map")
    return select_keypoints(points, normals, maps.contact, maps.part, maps.force, **kwargs)
