"""The paper's two-stage initialisation and keypoint-guided optimisation (batched, deterministic).

Stage 1 (closed form): the mean-pose hand part centres of the keypoint parts are registered onto the
keypoint targets by weighted rigid registration (weights: the keypoints' normal forces), giving the
global rotation and translation of a hand in the mean pose.
Stage 2: Adam on global pose and finger pose to the keypoints (L_kp only).
Stage 3: Adam on shape, pose, global pose with
``w_kp L_kp + w_c L_c + w_pene L_pene + w_reg (|theta|^2 + |beta|^2)`` plus a self-penetration term;
finger poses are projected onto the layer's anatomical limits after every step of stages 2 and 3.

Penetration (L_pene) has two halves so both thin objects and fingertips are covered: the object SDF at
the hand vertices (``obj.sdf``: hand inside object), and the hand-inside test at the object points
(:func:`losses.inside_hand_penetration`: object points behind the nearest hand vertex's normal).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.config import OptimConfig
from forcegrasp.model.optimize.registration import (
    axis_angle_to_matrix,
    flipped_registrations,
    matrix_to_axis_angle,
    rigid_to_hand_params,
    weighted_kabsch,
)


@dataclass
class Targets:
    """Target maps and keypoints, stacked per batch element.

    Attributes:
        contact: (B, N) in [0, 1]; part: (B, N) long; force: (B, N) newtons.
        kp_parts: (B, K) long; kp_targets: (B, K, 3) metres; kp_forces: (B, K) newtons;
        kp_mask: (B, K) 1.0 where a keypoint exists (K is the largest keypoint count of the batch).
    """

    contact: torch.Tensor
    part: torch.Tensor
    force: torch.Tensor
    kp_parts: torch.Tensor
    kp_targets: torch.Tensor
    kp_forces: torch.Tensor
    kp_mask: torch.Tensor


@dataclass
class OptimResult:
    """What :func:`optimize_grasp` returns (B grasps of one object).

    Attributes:
        global_orient: (B, 3) axis-angle rad; hand_pose: (B, 45) rad; betas: (B, 10); transl: (B, 3) m.
        hand: the final ``HandOutput``.
        losses: final per-grasp terms, each (B,) numpy: ``kp`` (m^2), ``contact``, ``pene_sdf`` (m, sum
            over vertices), ``pene_inside`` (m, sum over object points), ``self_pene``, ``reg``,
            ``total`` (the weighted stage-3 loss), ``max_depth_m`` (deepest hand vertex in the object).
        keypoints: the keypoint selection used per grasp (whatever object was given or selected).
        history: mean total loss per step, per stage (``"stage2"``, ``"stage3"``).
        steps: steps run per stage (early stop may end a stage before its count).
        init: stage-1 global parameters ``global_orient`` (B, 3), ``transl`` (B, 3).
    """

    global_orient: torch.Tensor
    hand_pose: torch.Tensor
    betas: torch.Tensor
    transl: torch.Tensor
    hand: HandOutput
    losses: dict[str, np.ndarray]
    keypoints: list[Any]
    history: dict[str, list[float]] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=dict)
    init: dict[str, torch.Tensor] = field(default_factory=dict)

    def take(self, rows: Sequence[int]) -> OptimResult:
        """The grasps ``rows`` of this result, in that order: parameters, hand, per-grasp losses,
        keypoints and stage-1 starts; ``history`` (batch means) and ``steps`` are kept whole."""
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
        return OptimResult(
            global_orient=self.global_orient.detach()[idx],
            hand_pose=self.hand_pose.detach()[idx],
            betas=self.betas.detach()[idx],
            transl=self.transl.detach()[idx],
            hand=self.hand.take(idx),
            losses={k: np.asarray(v)[idx.numpy()] for k, v in self.losses.items()},
            keypoints=[self.keypoints[int(r)] for r in idx],
            history=dict(self.history),
            steps=dict(self.steps),
            init={k: v.detach()[idx] for k, v in self.init.items()},
        )


def _get(obj: Any, *names: str) -> Any:
    for n in names:
        if isinstance(obj, dict) and n in obj:
            return obj[n]
        if hasattr(obj, n):
            return getattr(obj, n)
    raise AttributeError(f"{type(obj).__name__} has none of {names}")


def _maps_arrays(maps: Any, n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(contact, part, force) each (N,) from a ContactMaps-like object, a dict or a 3-tuple."""
    if isinstance(maps, tuple | list) and len(maps) == 3 and not hasattr(maps, "contact"):
        c, p, f = maps
    else:
        c = _get(maps, "contact", "contacts", "C")
        p = _get(maps, "part", "parts", "P")
        f = _get(maps, "force", "forces", "F")
    out = []
    for name, a, dt in (
        ("contact", c, np.float32),
        ("part", p, np.int64),
        ("force", f, np.float32),
    ):
        arr = a.detach().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a)
        arr = arr.astype(dt).reshape(-1)
        if arr.shape[0] != n_points:
            raise ValueError(
                f"{name} map has {arr.shape[0]} values; the object has {n_points} points"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} map is not finite")
        out.append(arr)
    return out[0], out[1], out[2]


def _kp_arrays(kp: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    parts = np.asarray(_get(kp, "parts"), dtype=np.int64).reshape(-1)
    targets = np.asarray(_get(kp, "targets"), dtype=np.float32).reshape(-1, 3)
    try:
        forces = np.asarray(_get(kp, "forces"), dtype=np.float32).reshape(-1)
    except AttributeError:
        forces = np.ones(parts.shape[0], dtype=np.float32)
    if parts.shape[0] == 0 or parts.shape[0] != targets.shape[0]:
        raise ValueError(
            f"keypoints need matching parts and targets; got {parts.shape}, {targets.shape}"
        )
    if ((parts < 0) | (parts > 15)).any():
        raise ValueError(f"keypoint parts must be in [0, 16); got {parts.tolist()}")
    return parts, targets, forces


def select_keypoints_for(
    obj: GraspObject,
    contact: np.ndarray,
    part: np.ndarray,
    force: np.ndarray,
    gravity_mps2: np.ndarray | tuple[float, float, float] = (0.0, 0.0, -9.81),
    offset_m: float = 0.005,
) -> Any:
    """The paper's keypoint selection (``forcegrasp.model.keypoints``) on one set of maps.

    ``gravity_mps2`` is the acceleration in m/s^2 (the canonical frame's -z by default); targets lie
    ``offset_m`` outside the surface (the paper's r = 5 mm).
    """
    from forcegrasp.model.keypoints import select_keypoints

    return select_keypoints(
        points=np.asarray(obj.points, dtype=np.float64),
        normals=np.asarray(obj.normals, dtype=np.float64),
        contact=np.asarray(contact, dtype=np.float64),
        part=np.asarray(part, dtype=np.int64),
        force=np.asarray(force, dtype=np.float64),
        gravity_mps2=np.asarray(gravity_mps2, dtype=np.float64),
        offset_m=offset_m,
    )


def check_layer(layer: Any) -> None:
    """The optimiser drives the full 45-D pose; a PCA layer is refused with a clear message."""
    if getattr(layer, "use_pca", False):
        raise ValueError("optimize needs a hand layer with the full 45-D pose (use_pca=False)")


def pose_argument(layer: Any, full_pose: torch.Tensor) -> torch.Tensor:
    """The ``hand_pose`` forward argument giving ``full_pose`` (a layer may add a mean-pose offset)."""
    off = getattr(layer, "pose_offset", None)
    return full_pose if off is None else full_pose - off.to(full_pose.dtype)


def build_targets(
    obj: GraspObject,
    maps: Any | Sequence[Any],
    keypoints: Any | Sequence[Any] | None,
    batch: int,
    kp_offset_m: float = 0.005,
) -> tuple[Targets, list[Any]]:
    """Stack one or ``batch`` map sets and keypoint selections (selecting keypoints when None)."""
    n = int(obj.points.shape[0])
    maps_list = list(maps) if _is_sequence_of_maps(maps) else [maps]
    if len(maps_list) not in (1, batch):
        raise ValueError(f"got {len(maps_list)} map sets for a batch of {batch}")
    arrays = [_maps_arrays(m, n) for m in maps_list]
    if len(arrays) == 1:
        arrays = arrays * batch
    if keypoints is None:
        kps: list[Any] = []
        cache: dict[int, Any] = {}
        for i, (c, p, f) in enumerate(arrays):
            key = id(maps_list[i if len(maps_list) > 1 else 0])
            if key not in cache:
                cache[key] = select_keypoints_for(obj, c, p, f, offset_m=kp_offset_m)
            kps.append(cache[key])
    else:
        kps = list(keypoints) if isinstance(keypoints, list | tuple) else [keypoints]
        if len(kps) == 1:
            kps = kps * batch
        if len(kps) != batch:
            raise ValueError(f"got {len(kps)} keypoint selections for a batch of {batch}")
    kp_arr = [_kp_arrays(k) for k in kps]
    kmax = max(a[0].shape[0] for a in kp_arr)
    kp_parts = np.zeros((batch, kmax), np.int64)
    kp_t = np.zeros((batch, kmax, 3), np.float32)
    kp_f = np.zeros((batch, kmax), np.float32)
    kp_m = np.zeros((batch, kmax), np.float32)
    for b, (pp, tt, ff) in enumerate(kp_arr):
        k = pp.shape[0]
        kp_parts[b, :k], kp_t[b, :k], kp_f[b, :k], kp_m[b, :k] = pp, tt, ff, 1.0
    t = Targets(
        contact=torch.from_numpy(np.stack([a[0] for a in arrays])),
        part=torch.from_numpy(np.stack([a[1] for a in arrays])),
        force=torch.from_numpy(np.stack([a[2] for a in arrays])),
        kp_parts=torch.from_numpy(kp_parts),
        kp_targets=torch.from_numpy(kp_t),
        kp_forces=torch.from_numpy(kp_f),
        kp_mask=torch.from_numpy(kp_m),
    )
    return t, kps


def _is_sequence_of_maps(maps: Any) -> bool:
    if not isinstance(maps, list | tuple):
        return False
    if len(maps) == 3 and all(isinstance(m, np.ndarray | torch.Tensor) for m in maps):
        return False  # one (contact, part, force) triple
    return True


def registration_points(layer: Any, t: Targets) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 1's correspondences: the mean-pose part centres of the keypoint parts (B, K, 3) and
    their weights (B, K), the keypoints' normal forces (uniform when all are zero) times the mask."""
    centres = torch.as_tensor(layer.part_centres, dtype=torch.float32)  # (16, 3)
    w = t.kp_forces.clamp(min=0.0) * t.kp_mask
    no_force = w.sum(-1, keepdim=True) <= 1e-9
    return centres[t.kp_parts], torch.where(no_force, t.kp_mask, w)


def stage1_registration(layer: Any, t: Targets) -> tuple[torch.Tensor, torch.Tensor]:
    """Closed-form stage 1: global_orient (B, 3), transl (B, 3) of the mean-pose hand, registered
    onto the keypoint targets (:func:`registration_points`)."""
    src, w = registration_points(layer, t)
    rot, tr = weighted_kabsch(src, t.kp_targets, w)
    root = _root_joint(layer)
    return rigid_to_hand_params(rot, tr, root)


def _root_joint(layer: Any) -> torch.Tensor:
    """(3,) rest root joint at zero betas (the centre of MANO's global rotation)."""
    if hasattr(layer, "root_joint"):
        return torch.as_tensor(layer.root_joint(), dtype=torch.float32).reshape(-1, 3)[0]
    with torch.no_grad():
        return layer(hand_pose=pose_argument(layer, torch.zeros(1, 45))).joints[0, 0]


def _jitter(
    go: torch.Tensor, tr: torch.Tensor, t: Targets, cfg: OptimConfig, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Seeded perturbation of the batch elements that repeat an earlier element's keypoints."""
    bsz = go.shape[0]
    if bsz == 1 or (cfg.init_jitter_rad == 0 and cfg.init_jitter_m == 0):
        return go, tr
    go = go.clone()
    tr = tr.clone()
    seen: list[torch.Tensor] = []
    for b in range(bsz):
        key = torch.cat([t.kp_parts[b].float(), t.kp_targets[b].reshape(-1)])
        dup = any(torch.equal(key, s) for s in seen)
        seen.append(key)
        if not dup:
            continue
        dr = torch.randn(3, generator=gen) * cfg.init_jitter_rad
        r = axis_angle_to_matrix(dr[None])[0] @ axis_angle_to_matrix(go[b : b + 1])[0]
        go[b] = matrix_to_axis_angle(r[None])[0]
        tr[b] = tr[b] + torch.randn(3, generator=gen) * cfg.init_jitter_m
    return go, tr


class _EarlyStop:
    def __init__(self, cfg: OptimConfig) -> None:
        self.cfg = cfg
        self.hist: list[float] = []

    def push(self, value: float) -> bool:
        self.hist.append(value)
        w = self.cfg.early_stop_window
        if len(self.hist) < max(self.cfg.min_steps, w + 1):
            return False
        old, new = self.hist[-w - 1], self.hist[-1]
        return abs(old - new) <= self.cfg.early_stop_rel * max(abs(old), 1e-12)


def _limits(layer: Any) -> tuple[torch.Tensor, torch.Tensor]:
    lo = torch.as_tensor(layer.pose_lower, dtype=torch.float32)
    hi = torch.as_tensor(layer.pose_upper, dtype=torch.float32)
    return lo, hi


def keypoint_term(out: HandOutput, t: Targets) -> torch.Tensor:
    """L_kp per grasp (B,), m^2: the part centres of ``out`` against the keypoint targets."""
    return L.keypoint_loss(
        L.part_centres_from_joints(out.joints), t.kp_parts, t.kp_targets, t.kp_mask
    )


def stage3_terms(
    obj: GraspObject,
    layer: Any,
    out: HandOutput,
    t: Targets,
    cfg: OptimConfig,
    obj_points: torch.Tensor,
    nn: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """The unweighted stage-3 loss terms, each (B,).

    ``nn``: cached ``(idx, nearest)`` of :func:`losses.target_vertex_index` (computed when None).
    """
    kp = keypoint_term(out, t)
    if nn is None:
        nn = contact_vertex_index(obj_points, out, t, cfg)
    idx, nearest = nn
    contact = L.contact_loss_at(L.distances_to(obj_points, out.vertices, idx), t.contact)
    sdf = L.sdf_for_penetration(obj, out.vertices, cfg.pene_sdf_margin_m)
    pene_sdf = L.sdf_penetration(sdf, cfg.pene_sdf_margin_m)
    if cfg.inside_test:
        normals = L.vertex_normals(out.vertices, out.faces)
        pene_in = L.inside_hand_penetration(obj_points, out.vertices, normals, nearest)
    else:
        pene_in = torch.zeros_like(pene_sdf)
    selfp = L.self_penetration(out.joints, cfg.self_pene_radius_m)
    reg = L.regulariser(out.hand_pose, out.betas)
    return {
        "kp": kp,
        "contact": contact,
        "pene_sdf": pene_sdf,
        "pene_inside": pene_in,
        "self_pene": selfp,
        "reg": reg,
        "max_depth_m": torch.relu(-sdf).amax(-1).detach(),
    }


def contact_vertex_index(
    obj_points: torch.Tensor, out: HandOutput, t: Targets, cfg: OptimConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest vertices for the contact term: target part above the threshold, whole hand below."""
    return L.target_vertex_index(
        obj_points, out.vertices, out.parts, t.part, t.contact > cfg.contact_threshold
    )


def weighted_total(terms: dict[str, torch.Tensor], cfg: OptimConfig) -> torch.Tensor:
    """The stage-3 objective per grasp (B,), with the unit scales of ``cfg``."""
    return (
        cfg.w_kp * cfg.kp_scale_per_m2 * terms["kp"]
        + cfg.w_contact * terms["contact"]
        + cfg.w_pene * cfg.pene_scale_per_m * (terms["pene_sdf"] + terms["pene_inside"])
        + cfg.w_reg * terms["reg"]
        + cfg.w_self_pene * cfg.kp_scale_per_m2 * terms["self_pene"]
    )


@dataclass(frozen=True)
class Prune:
    """Keep only some grasps of the batch partway through stage 3 (``optimize_grasp(prune=)``).

    After ``after_steps`` steps of stage 3 (or at its end, if it ends sooner) ``choose`` gets the
    batch's hands (a ``HandOutput`` of B grasps, no gradient) and returns the rows to go on with;
    the others are dropped, and the kept ones continue as they would have in the whole batch
    (every loss term is per grasp and Adam's moments are taken with them; the same to float32
    rounding, since a smaller batch may sum in another order). The result then holds the kept
    rows, in ``choose``'s order."""

    after_steps: int
    choose: Callable[[HandOutput], Sequence[int]]


def take_targets(t: Targets, rows: torch.Tensor) -> Targets:
    """The batch rows ``rows`` (long) of ``t``, in that order (the keypoint width K is kept)."""
    return Targets(**{f: getattr(t, f)[rows] for f in t.__dataclass_fields__})


def _take_adam_rows(
    opt: torch.optim.Adam, params: list[torch.Tensor], rows: torch.Tensor
) -> tuple[torch.optim.Adam, list[torch.Tensor]]:
    """A new Adam over the rows ``rows`` of each of ``params`` (B, ...), its moments and step count
    carried over, so that each kept row's next steps are those it would have taken in the batch."""
    new = [q.detach()[rows].clone().requires_grad_(True) for q in params]
    group = opt.param_groups[0]
    out = torch.optim.Adam(new, lr=group["lr"], betas=group["betas"], eps=group["eps"])
    for old, q in zip(params, new, strict=True):
        st = opt.state.get(old)
        if st:
            out.state[q] = {
                "step": st["step"].clone(),
                "exp_avg": st["exp_avg"][rows].clone(),
                "exp_avg_sq": st["exp_avg_sq"][rows].clone(),
            }
    return out, new


def repeat_targets(t: Targets, times: int) -> Targets:
    """Each batch row of ``t`` repeated ``times`` times in a row (rows b * times + c)."""
    if times == 1:
        return t
    return Targets(
        **{f: getattr(t, f).repeat_interleave(times, dim=0) for f in t.__dataclass_fields__}
    )


def flipped_starts(
    layer: Any, t: Targets, go: torch.Tensor, tr: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Three stage-1 starts per grasp: ``(go, tr)`` and its two half-turns (:func:`flipped_registrations`).

    Args:
        go, tr: (B, 3) the MANO global parameters of stage 1 (radians, metres).

    Returns:
        global_orient (3 B, 3), transl (3 B, 3), rows ``3 b + c`` (c = 0 the given start).
    """
    root = _root_joint(layer).to(tr.dtype)
    rot = axis_angle_to_matrix(go)
    rigid_t = tr + root - (rot @ root.unsqueeze(-1)).squeeze(-1)  # x -> R x + t of the MANO motion
    src, w = registration_points(layer, t)
    rots, ts = flipped_registrations(rot, rigid_t, src, t.kp_targets, w)  # (B, 3, 3, 3), (B, 3, 3)
    go_c, tr_c = rigid_to_hand_params(rots.reshape(-1, 3, 3), ts.reshape(-1, 3), root)
    return go_c, tr_c


def run_stage2(
    obj: GraspObject,
    layer: Any,
    t: Targets,
    go0: torch.Tensor,
    tr0: torch.Tensor,
    pose0: torch.Tensor,
    cfg: OptimConfig,
    limits: tuple[torch.Tensor, torch.Tensor],
    on_step: Callable[[int], None] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[float]]:
    """Stage 2: Adam on global pose and finger pose to the keypoints, from (B, 3), (B, 3), (B, 45).

    With ``cfg.stage2_w_pene`` > 0 the hand's penetration of the object (the SDF half of L_pene) is
    added to the keypoint term. ``on_step`` gets the number of steps done after each step. Returns
    the final global_orient, transl, hand_pose and the mean loss per step.
    """
    lo, hi = limits
    go = go0.clone().requires_grad_(True)
    tr = tr0.clone().requires_grad_(True)
    pose = pose0.clone().requires_grad_(True)
    betas = torch.zeros(go.shape[0], 10)
    opt = torch.optim.Adam(
        [
            {"params": [go, pose], "lr": cfg.stage2_lr},
            {"params": [tr], "lr": cfg.stage2_lr * cfg.stage2_transl_lr_scale},
        ]
    )
    stop = _EarlyStop(cfg)
    history: list[float] = []
    for _ in range(cfg.stage2_steps):
        opt.zero_grad(set_to_none=True)
        out = layer(global_orient=go, hand_pose=pose_argument(layer, pose), betas=betas, transl=tr)
        kp = keypoint_term(out, t)
        loss = cfg.kp_scale_per_m2 * kp
        if cfg.stage2_w_pene > 0:
            sdf = L.sdf_for_penetration(obj, out.vertices, cfg.pene_sdf_margin_m)
            pene = L.sdf_penetration(sdf, cfg.pene_sdf_margin_m)
            loss = loss + cfg.stage2_w_pene * cfg.pene_scale_per_m * pene
        loss.sum().backward()
        opt.step()
        with torch.no_grad():
            pose.copy_(torch.minimum(torch.maximum(pose, lo), hi))
        history.append(float(loss.detach().mean()))
        if on_step is not None:
            on_step(len(history))
        if stop.push(history[-1]):
            break
    return go.detach(), tr.detach(), pose.detach(), history


def best_start(
    obj: GraspObject,
    layer: Any,
    t: Targets,
    go: torch.Tensor,
    tr: torch.Tensor,
    pose: torch.Tensor,
    cfg: OptimConfig,
    starts: int,
) -> torch.Tensor:
    """(B,) the start of each grasp whose stage-2 hand has the least keypoint + penetration loss.

    The two terms are stage 3's, with its weights: ``w_kp`` L_kp and ``w_pene`` times the SDF half of
    L_pene, over rows ``starts * b + c`` of the (starts B,) inputs.
    """
    with torch.no_grad():
        out = layer(global_orient=go, hand_pose=pose_argument(layer, pose), transl=tr)
        kp = keypoint_term(out, t)
        pene = L.sdf_penetration(obj.sdf(out.vertices), cfg.pene_sdf_margin_m)
        score = cfg.w_kp * cfg.kp_scale_per_m2 * kp + cfg.w_pene * cfg.pene_scale_per_m * pene
    return score.reshape(-1, starts).argmin(dim=1)


def optimize_grasp(
    obj: GraspObject,
    maps: Any | Sequence[Any],
    keypoints: Any | Sequence[Any] | None = None,
    *,
    layer: Any = None,
    batch_size: int = 1,
    seed: int = 0,
    config: OptimConfig | None = None,
    progress: Callable[[float], None] | None = None,
    prune: Prune | None = None,
) -> OptimResult:
    """Fit B hands to target maps on ``obj`` (the paper's two-stage initialisation + optimisation).

    Args:
        obj: the object (canonical frame, metres).
        maps: contact (N,), part (N,), force (N,) on ``obj.points``: a ``ContactMaps``, a dict, a
            (contact, part, force) tuple, or a list of B of these (one per grasp).
        keypoints: a ``KeypointSelection`` (attributes ``parts (K,)``, ``targets (K, 3)`` metres,
            ``forces (K,)`` newtons), a list of B of them, or None to select them from ``maps``.
        layer: the hand layer (default ``HandLayer.default()``).
        batch_size: B, grasps optimised together.
        seed: seeds the perturbation of repeated starts; the result is deterministic for a seed.
        config: iteration counts, learning rates and weights (default: the paper's).
        progress: called after every Adam step with the share of the steps done (of
            ``stage2_steps + stage3_steps``; a stage that stops early skips ahead), and with 1.0 at
            the end. An exception it raises stops the optimisation (a cancelled job).
        prune: keep only the rows ``prune.choose`` names partway through stage 3 (``Prune``); the
            result then holds those rows, in that order.

    Returns:
        :class:`OptimResult`.
    """
    cfg = config or OptimConfig()
    if batch_size < 1:
        raise ValueError("batch_size must be >= 1")
    if layer is None:
        from forcegrasp.model.hand import HandLayer

        layer = HandLayer.default()
    check_layer(layer)
    gen = torch.Generator().manual_seed(int(seed))
    t, kps = build_targets(obj, maps, keypoints, batch_size, cfg.kp_offset_m)
    bsz = batch_size
    obj_points = torch.as_tensor(obj.points, dtype=torch.float32)
    lo, hi = _limits(layer)

    # Stage 1: closed form (and, with ``stage1_flips``, its two half-turns as further starts).
    go0, tr0 = stage1_registration(layer, t)
    go0, tr0 = _jitter(go0, tr0, t, cfg, gen)
    starts = 3 if cfg.stage1_flips else 1
    t2 = repeat_targets(t, starts)
    go_s, tr_s = flipped_starts(layer, t, go0, tr0) if starts > 1 else (go0, tr0)
    mean = torch.as_tensor(layer.mean_pose, dtype=torch.float32)
    pose_s = mean.expand(bsz * starts, -1).clone().clamp(lo, hi)
    history: dict[str, list[float]] = {"stage2": [], "stage3": []}
    steps: dict[str, int] = {"stage1": 1}

    total_steps = max(1, cfg.stage2_steps + cfg.stage3_steps)

    def report(done: int) -> None:
        if progress is not None:
            progress(min(1.0, done / total_steps))

    # Stage 2: global pose + finger pose to the keypoints.
    go, tr, pose, history["stage2"] = run_stage2(
        obj, layer, t2, go_s, tr_s, pose_s, cfg, (lo, hi), on_step=report
    )
    steps["stage2"] = len(history["stage2"])
    if starts > 1:
        best = best_start(obj, layer, t2, go, tr, pose, cfg, starts)  # (B,) in [0, starts)
        rows = torch.arange(bsz) * starts + best
        go0, tr0 = go_s[rows], tr_s[rows]
        go, tr, pose = go[rows], tr[rows], pose[rows]
    go, tr, pose = go.requires_grad_(True), tr.requires_grad_(True), pose.requires_grad_(True)
    betas = torch.zeros(bsz, 10, requires_grad=True)

    # Stage 3: the full loss on shape and pose.
    params = [go, tr, pose] + ([betas] if cfg.optimise_betas else [])
    opt = torch.optim.Adam(params, lr=cfg.stage3_lr)
    stop = _EarlyStop(cfg)
    n3 = 0
    nn = None
    pending = prune

    def take_rows() -> None:
        """Apply ``prune``: the chosen rows of every per-grasp state go on, the rest are dropped."""
        nonlocal opt, params, go, tr, pose, betas, t, nn, go0, tr0, kps, stop, pending
        assert pending is not None
        with torch.no_grad():
            now = layer(
                global_orient=go, hand_pose=pose_argument(layer, pose), betas=betas, transl=tr
            )
        rows = torch.as_tensor(np.asarray(pending.choose(now), dtype=np.int64))
        opt, params = _take_adam_rows(opt, params, rows)
        go, tr, pose = params[0], params[1], params[2]
        betas = params[3] if cfg.optimise_betas else betas.detach()[rows].requires_grad_(True)
        t = take_targets(t, rows)
        nn = None if nn is None else (nn[0][rows], nn[1][rows])
        go0, tr0 = go0[rows], tr0[rows]
        kps = [kps[int(r)] for r in rows]
        stop = _EarlyStop(cfg)  # the batch mean it watches has changed
        pending = None

    for step in range(cfg.stage3_steps):
        opt.zero_grad(set_to_none=True)
        out = layer(global_orient=go, hand_pose=pose_argument(layer, pose), betas=betas, transl=tr)
        if step % cfg.nn_every == 0:
            nn = contact_vertex_index(obj_points, out, t, cfg)
        terms = stage3_terms(obj, layer, out, t, cfg, obj_points, nn)
        total = weighted_total(terms, cfg)
        total.sum().backward()
        opt.step()
        with torch.no_grad():
            pose.copy_(torch.minimum(torch.maximum(pose, lo), hi))
        n3 += 1
        report(cfg.stage2_steps + n3)
        history["stage3"].append(float(total.detach().mean()))
        if pending is not None and n3 == pending.after_steps:
            take_rows()
        elif stop.push(history["stage3"][-1]):
            break
    if pending is not None:  # stage 3 ended before the prune step
        take_rows()
    steps["stage3"] = n3

    with torch.no_grad():
        out = layer(global_orient=go, hand_pose=pose_argument(layer, pose), betas=betas, transl=tr)
        terms = stage3_terms(obj, layer, out, t, cfg, obj_points)
        total = weighted_total(terms, cfg)
    losses = {k: v.detach().cpu().numpy().astype(np.float64) for k, v in terms.items()}
    losses["total"] = total.detach().cpu().numpy().astype(np.float64)
    report(total_steps)
    return OptimResult(
        global_orient=go.detach().clone(),
        hand_pose=pose.detach().clone(),
        betas=betas.detach().clone(),
        transl=tr.detach().clone(),
        hand=out,
        losses=losses,
        keypoints=kps,
        history=history,
        steps=steps,
        init={"global_orient": go0.detach(), "transl": tr0.detach()},
    )
