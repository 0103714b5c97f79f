"""Keypoints chosen without forces: the optimiser's guide for the ``no-force`` ablation.

The paper's ablation 1 ("no force prediction in training and inference") has a generator without
the force branch, so no stability energy can be computed (it needs the forces) and the keypoint
selection of ``forcegrasp.model.keypoints`` cannot run. Our optimiser still needs keypoints for its
stage-1 registration and its L_kp term, so the ablation keeps them but chooses them by geometry
alone, with no force anywhere:

1. Contact points, clusters per part: as ``select_keypoints`` (``C > 0.11``; average-linkage
   clusters of ``|x_i - x_j| + 0.1 (1 - n_i . n_j)`` cut at 0.08).
2. Per cluster: contact centre and normal weighted by the contact likelihood ``C_i`` (not by
   force), and its contact mass ``sum C_i``.
3. Per part, the cluster of the largest contact mass; then the ``n_kp`` parts of the largest contact
   mass (ties to the lower part id). Fewer contact parts than ``n_kp``: all of them.
4. Targets ``q = p + r n``, r = 5 mm, as for the full method.

The selection's ``forces`` are zeros, so the optimiser's stage-1 registration weighs the keypoints
uniformly ("optimiser without keypoint forces"); its ``energy`` is NaN (none was computed).
"""

from __future__ import annotations

import numpy as np

from forcegrasp.model.keypoints import (
    CLUSTER_DISTANCE,
    CLUSTER_NORMAL_WEIGHT,
    CONTACT_THRESHOLD,
    TARGET_OFFSET_M,
    ClusterCandidate,
    KeypointSelection,
    aggregate_cluster,
    cluster_points,
)


def select_keypoints_without_forces(
    points: np.ndarray,
    normals: np.ndarray,
    contact: np.ndarray,
    part: np.ndarray,
    n_kp: int = 3,
    contact_threshold: float = CONTACT_THRESHOLD,
    offset_m: float = TARGET_OFFSET_M,
    cluster_distance: float = CLUSTER_DISTANCE,
    normal_weight: float = CLUSTER_NORMAL_WEIGHT,
) -> KeypointSelection:
    """Choose ``n_kp`` hand parts and targets from contact and part maps only (module docstring).

    Args:
        points: (N, 3) object samples, metres. normals: (N, 3) unit outward.
        contact: (N,) contact likelihood in [0, 1]. part: (N,) hand part 0..15.
    Returns:
        ``KeypointSelection`` with ``forces`` and ``part_forces`` zero and ``energy`` NaN;
        ``candidates`` hold each cluster (its ``force`` field 0, its ``energy`` the negated contact
        mass, the quantity the choice minimised).
    """
    if n_kp < 1:
        raise ValueError(f"n_kp must be >= 1, got {n_kp}")
    x = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    c = np.asarray(contact, dtype=np.float64).reshape(-1)
    p = np.asarray(part).reshape(-1).astype(np.int64)
    if x.shape != (len(c), 3) or n.shape != x.shape or p.shape != c.shape:
        raise ValueError("points, normals (N, 3) and contact, part (N,) must match")
    if not (np.isfinite(x).all() and np.isfinite(n).all() and np.isfinite(c).all()):
        raise ValueError("points, normals and contact must be finite")
    if ((p < 0) | (p >= 16)).any():
        raise ValueError("part ids must be in 0..15")
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    if (nn < 1e-9).any():
        raise ValueError("normals must be non-zero")
    n = n / nn

    in_contact = c > contact_threshold
    candidates: dict[int, list[ClusterCandidate]] = {}
    chosen: dict[int, int] = {}
    mass: dict[int, float] = {}
    for h in np.unique(p[in_contact]):
        ids = np.nonzero(in_contact & (p == h))[0]
        labels = cluster_points(x[ids], n[ids], cluster_distance, normal_weight)
        cands = []
        for lab in range(int(labels.max()) + 1):
            sel = ids[labels == lab]
            centre, normal, m = aggregate_cluster(x[sel], n[sel], c[sel])  # C-weighted, sum C
            cands.append(ClusterCandidate(int(h), centre, normal, 0.0, sel, -m))
        best = int(np.argmin([cd.energy for cd in cands]))  # first of the largest masses
        candidates[int(h)], chosen[int(h)], mass[int(h)] = cands, best, -cands[best].energy

    parts_h = np.array(sorted(candidates), dtype=np.int64)
    empty3 = np.zeros((0, 3))
    if len(parts_h) == 0:
        return KeypointSelection(
            parts=np.zeros(0, dtype=np.int64), centres=empty3, normals=empty3, targets=empty3,
            forces=np.zeros(0), energy=float("nan"), contact_parts=parts_h,
            part_centres=empty3, part_normals=empty3, part_forces=np.zeros(0),
        )  # fmt: skip
    reps = [candidates[int(h)][chosen[int(h)]] for h in parts_h]
    part_centres = np.array([r.centre for r in reps])
    part_normals = np.array([r.normal for r in reps])
    k = min(n_kp, len(parts_h))
    by_mass = sorted(range(len(parts_h)), key=lambda i: (-mass[int(parts_h[i])], int(parts_h[i])))
    pick = np.array(sorted(by_mass[:k]), dtype=np.int64)
    return KeypointSelection(
        parts=parts_h[pick],
        centres=part_centres[pick],
        normals=part_normals[pick],
        targets=part_centres[pick] + offset_m * part_normals[pick],
        forces=np.zeros(k),
        energy=float("nan"),
        contact_parts=parts_h,
        part_centres=part_centres,
        part_normals=part_normals,
        part_forces=np.zeros(len(parts_h)),
        candidates=candidates,
        chosen_cluster=chosen,
        combinations=parts_h[pick][None],
        combination_energies=np.array([float("nan")]),
        visit_order=tuple(int(parts_h[i]) for i in by_mass),
    )
