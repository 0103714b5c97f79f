"""A physics-only grasp synthesizer (no learned model): training data and a baseline.

For one object (canonical frame, gravity ``g``):

1. Candidates. ``SynthConfig.pool_size(n)`` starts (``n * candidates_per_grasp``, at least
   ``candidate_pool_min``): a grasp-type pre-shape (power wrap, medium wrap, precision pinch, tripod,
   lateral pinch, spherical; :mod:`.preshapes`) chosen from the object's local size, an approach
   direction from below, the side or above (``approach_shares``; against gravity is one option
   among several), a spin about the approach; the palm (or the fingertips of a pinch) starts just
   off the surface on the approach line through the centre of mass.
2. Optimisation (Adam, batched): attraction of the grasp type's contact parts to the surface (object
   SDF at the hand vertices, per part), penetration (SDF at hand vertices + hand-inside test at object
   points), the force-closure energy with unknown normal forces (:mod:`.force_closure`: the QP is
   re-solved every ``fc_every`` steps; between solves its solution is held and the energy is
   differentiated through the contact positions, normals and strengths, Danskin's theorem), the same
   energy without the palm (a penalty when the palm alone carries the load), a thumb-opposition term,
   a pull towards the grasp type's pre-shape, self-penetration; finger poses are projected onto the
   hand's anatomical limits every step.
   Optionally (``SynthConfig.close``, off by default) every candidate's fingers are then closed in
   MuJoCo until a part reaches a target depth or the joint stalls (:mod:`.closing`).
3. Ranking. Each candidate is scored by its final force-closure energy with and without the palm,
   its deepest penetration and its number of contact parts; the best ``n`` are returned with their
   maps (contact and part from the final hand-object distances, force from the QP's part forces spread
   evenly over each part's contact points, as the labelling does) and keypoints
   (``forcegrasp.model.keypoints.select_keypoints`` on those maps).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from forcegrasp.model.hand.constants import FINGER_TIP_KEYPOINT, NUM_PARTS
from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.optimize import grip as G
from forcegrasp.model.optimize import losses as L
from forcegrasp.model.optimize.assess import (
    add_maps,
    assess_hands,
    object_inertia,
    soft_part_contacts,
    solve_contacts,
)
from forcegrasp.model.optimize.candidates import Candidate, make_candidates
from forcegrasp.model.optimize.config import SynthConfig
from forcegrasp.model.optimize.force_closure import (
    ForceClosureResult,
    energy_at_solution,
)
from forcegrasp.model.optimize.optimizer import check_layer, pose_argument, select_keypoints_for
from forcegrasp.model.optimize.preshapes import PRESHAPES
from forcegrasp.model.progress import progress_span


@dataclass
class SynthGrasp:
    """One synthesized grasp (canonical frame).

    Attributes:
        global_orient (3,), hand_pose (45,), betas (10,), transl (3,): MANO-format parameters.
        grasp_type: the pre-shape it started from.
        contact (N,), part (N,), force (N,) newtons: maps over ``obj.points``.
        keypoint_parts (K,), keypoint_points (K, 3) metres, keypoint_forces (K,) newtons.
        energies: ``fc_energy`` and ``fc_energy_no_palm`` ((m/s^2)^2 + (rad/s^2)^2), ``max_depth_mm``,
            ``n_contact_parts``, ``palm_force_share``, ``qp_force_n`` (sum of the QP's part forces,
            newtons), ``score`` (lower is better).
    """

    global_orient: np.ndarray
    hand_pose: np.ndarray
    betas: np.ndarray
    transl: np.ndarray
    grasp_type: str
    contact: np.ndarray
    part: np.ndarray
    force: np.ndarray
    keypoint_parts: np.ndarray
    keypoint_points: np.ndarray
    keypoint_forces: np.ndarray
    energies: dict[str, float]
    keypoints: Any = None


@dataclass
class SynthesisResult:
    """The ``n`` grasps of :func:`synthesize`, batched (and indexable as a list of :class:`SynthGrasp`).

    Attributes:
        hand: ``HandOutput`` of the n grasps.
        grasps: per-grasp records.
        contact, part, force: (n, N) maps stacked.
        keypoint_parts, keypoint_points, keypoint_forces: per grasp lists.
        energies: per grasp dicts (see :class:`SynthGrasp`).
        candidates: number of candidates optimised.
    """

    hand: HandOutput
    grasps: list[SynthGrasp]
    candidates: int
    timings: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.grasps)

    def __getitem__(self, i: int) -> SynthGrasp:
        return self.grasps[i]

    def __iter__(self):
        return iter(self.grasps)

    @property
    def contact(self) -> np.ndarray:
        return np.stack([g.contact for g in self.grasps])

    @property
    def part(self) -> np.ndarray:
        return np.stack([g.part for g in self.grasps])

    @property
    def force(self) -> np.ndarray:
        return np.stack([g.force for g in self.grasps])

    @property
    def keypoint_parts(self) -> list[np.ndarray]:
        return [g.keypoint_parts for g in self.grasps]

    @property
    def keypoint_points(self) -> list[np.ndarray]:
        return [g.keypoint_points for g in self.grasps]

    @property
    def keypoint_forces(self) -> list[np.ndarray]:
        return [g.keypoint_forces for g in self.grasps]

    @property
    def energies(self) -> list[dict[str, float]]:
        return [g.energies for g in self.grasps]


# ------------------------------------------------------------------------------------ optimisation


def _fc_torch(
    p: torch.Tensor,
    n: torch.Tensor,
    s: torch.Tensor,
    sol: ForceClosureResult,
    idx: np.ndarray,
    g: np.ndarray,
    cfg: SynthConfig,
    inertia: float,
) -> torch.Tensor:
    ii = torch.from_numpy(idx)
    return energy_at_solution(
        p[ii].double(),
        n[ii].double(),
        s[ii].double(),
        sol,
        gravity_mps2=g,
        mu=cfg.mu,
        mass=cfg.mass_kg,
        inertia=inertia,
    ).float()


def _thumb_opposition(joints: torch.Tensor, types: list[str]) -> torch.Tensor:
    """relu(cos + 0.3) of the angle at the CoM between the thumb tip and the opposing fingertips."""
    thumb = joints[:, FINGER_TIP_KEYPOINT["thumb"]]
    idx_only = torch.tensor([t in ("precision_pinch", "lateral_pinch") for t in types])
    fingers = torch.where(
        idx_only[:, None],
        joints[:, FINGER_TIP_KEYPOINT["index"]],
        0.5 * (joints[:, FINGER_TIP_KEYPOINT["index"]] + joints[:, FINGER_TIP_KEYPOINT["middle"]]),
    )
    a = thumb / thumb.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    b = fingers / fingers.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    return torch.relu((a * b).sum(-1) + 0.3)


def _part_mins(values: torch.Tensor, parts: torch.Tensor) -> torch.Tensor:
    """(B, V) -> (B, 16) minimum per hand part."""
    bsz = values.shape[0]
    init = torch.full((bsz, NUM_PARTS), 1e3, dtype=values.dtype)
    return init.scatter_reduce(1, parts[None].expand(bsz, -1), values, reduce="amin")


def optimise_candidates(
    obj: GraspObject,
    layer: Any,
    cands: list[Candidate],
    g_unit: np.ndarray,
    cfg: SynthConfig,
    obj_pts: torch.Tensor,
    obj_nrm: torch.Tensor,
    history: dict[str, list[float]] | None = None,
    on_step: Callable[[float], None] | None = None,
) -> dict[str, torch.Tensor]:
    """Optimise one chunk of candidates together; returns the final parameters.

    ``history``, when given, receives the batch-mean of every loss term per step. ``on_step``,
    when given, is called after every step with the share of steps done (it may raise to stop).
    """
    bsz = len(cands)
    types = [c.grasp_type for c in cands]
    go = torch.stack([c.global_orient for c in cands]).requires_grad_(True)
    tr = torch.stack([c.transl for c in cands]).requires_grad_(True)
    pose = torch.stack([c.pose for c in cands]).requires_grad_(True)
    prior = torch.stack([c.prior for c in cands])
    lo = torch.as_tensor(layer.pose_lower, dtype=torch.float32)
    hi = torch.as_tensor(layer.pose_upper, dtype=torch.float32)
    attract_w = torch.zeros(bsz, NUM_PARTS)
    for b, c in enumerate(cands):
        for h in PRESHAPES[c.grasp_type].contact_parts:
            attract_w[b, h] = 1.0
    squeeze_w = G.squeeze_parts(types)
    finger_mask = G.opposition_masks(types)
    squeeze_from = int(round(cfg.squeeze_start * cfg.steps))
    g = g_unit * cfg.gravity_mps2
    inertia = object_inertia(obj, cfg)
    opt = torch.optim.Adam(
        [
            {"params": [go], "lr": cfg.lr_rot},
            {"params": [tr], "lr": cfg.lr_transl},
            {"params": [pose], "lr": cfg.lr_pose},
        ]
    )
    sols: list[tuple[Any, ...]] = [()] * bsz
    nn_idx = None
    nearest: torch.Tensor | None = None
    vn: torch.Tensor | None = None
    # The force-closure terms (off by default) need the per-part contacts and the QP; without
    # them one nearest-vertex search per grasp serves the hand-inside test.
    need_fc = cfg.w_fc > 0 or cfg.w_palm_only > 0
    no_part = torch.zeros(bsz, obj_pts.shape[0], dtype=torch.long)
    no_use = torch.zeros(bsz, obj_pts.shape[0], dtype=torch.bool)
    for step in range(cfg.steps):
        opt.zero_grad(set_to_none=True)
        out = layer(global_orient=go, hand_pose=pose_argument(layer, pose), transl=tr)
        sdf = obj.sdf(out.vertices)
        squeezing = cfg.squeeze_depth_m > 0 and step >= squeeze_from
        allow = G.allowed_depth(out.parts, squeeze_w, cfg.squeeze_depth_m, squeezing)
        pmin = _part_mins(sdf, out.parts)
        target = squeeze_w * cfg.squeeze_depth_m if squeezing else 0.0
        attract = (attract_w * torch.relu(pmin + target)).sum(-1) * 100.0
        pene = torch.relu(-sdf - allow).sum(-1) * 100.0
        cap = torch.relu(-sdf - cfg.squeeze_cap_m).sum(-1) * 100.0
        refresh = step % cfg.nn_every == 0 or nearest is None
        if need_fc:
            if step % cfg.nn_every == 0:
                nn_idx = L.nearest_part_vertices(obj_pts, out.vertices, out.parts)
            per_part, nearest = L.part_distances(obj_pts, out.vertices, out.parts, nn_idx)
        elif refresh:
            _, nearest = L.target_vertex_index(obj_pts, out.vertices, out.parts, no_part, no_use)
        # Vertex normals only for the hand-inside test, refreshed with the nearest vertices (the
        # hand turns little in between); held without gradient.
        if refresh or vn is None:
            with torch.no_grad():
                vn = L.vertex_normals(out.vertices, out.faces)
        assert nearest is not None
        pene = (
            pene
            + G.inside_hand_penetration_allowed(obj_pts, out.vertices, vn, nearest, allow) * 100.0
        )
        if need_fc:
            cp, cn, cs, _ = soft_part_contacts(per_part, obj_pts, obj_nrm)
            if step % cfg.fc_every == 0:
                pn, nn_, sn = (x.detach().double().numpy() for x in (cp, cn, cs))
                new = []
                for b in range(bsz):
                    act = sn[b] > 0.02
                    sol_all, i_all = solve_contacts(pn[b], nn_[b], sn[b], act, g, cfg, inertia)
                    act_np = act.copy()
                    act_np[0] = False
                    sol_np, i_np = solve_contacts(pn[b], nn_[b], sn[b], act_np, g, cfg, inertia)
                    new.append((sol_all, i_all, sol_np, i_np))
                sols = new
            # The strengths enter as held at the last solve: through stale force values their
            # gradient pushed contacts away. Making contact is the attraction term's job; this
            # term moves where on the surface the parts touch.
            cs_held = cs.detach()
            fc = torch.stack(
                [
                    _fc_torch(cp[b], cn[b], cs_held[b], sols[b][0], sols[b][1], g, cfg, inertia)
                    for b in range(bsz)
                ]
            )
            fc_np = torch.stack(
                [
                    _fc_torch(cp[b], cn[b], cs_held[b], sols[b][2], sols[b][3], g, cfg, inertia)
                    for b in range(bsz)
                ]
            )
        else:
            fc = fc_np = torch.zeros(bsz)
        # The pads' deepest vertices and normals, read by both pad terms (once per step).
        pads = (
            G.pad_contacts(obj, out.vertices, sdf, out.parts)
            if cfg.w_oppose > 0 or cfg.w_antipode > 0
            else None
        )
        if cfg.w_oppose > 0:
            oppose, _ = G.opposition_term(obj, out.vertices, sdf, out.parts, finger_mask, pads=pads)
        else:
            oppose = torch.zeros(bsz)
        if cfg.w_antipode > 0:
            antipode = G.antipode_term(
                obj, out.vertices, sdf, out.parts, finger_mask, pads=pads, mode=cfg.antipode_mode
            )
        else:
            antipode = torch.zeros(bsz)
        if cfg.w_cover > 0 and squeezing:
            cover = G.escape_cover_term(obj, out.vertices, sdf)
        else:
            cover = torch.zeros(bsz)
        thumb = _thumb_opposition(out.joints, types)
        prior_l = ((pose - prior) ** 2).sum(-1)
        selfp = L.self_penetration(out.joints, 0.007) * 1e4
        loss = (
            cfg.w_attract * attract
            + cfg.w_pene * pene
            + cfg.w_cap * cap
            + cfg.w_fc * fc
            + cfg.w_palm_only * fc_np
            + cfg.w_thumb * thumb * 100.0
            + cfg.w_oppose * oppose * 100.0
            + cfg.w_cover * cover
            + cfg.w_antipode * antipode
            + cfg.w_prior * prior_l
            + cfg.w_self_pene * selfp
        )
        loss.sum().backward()
        opt.step()
        with torch.no_grad():
            pose.copy_(torch.minimum(torch.maximum(pose, lo), hi))
        if history is not None:
            terms = {"attract": attract, "pene": pene, "cap": cap, "fc": fc, "fc_no_palm": fc_np,
                     "thumb": thumb, "oppose": oppose, "cover": cover, "antipode": antipode, "prior": prior_l, "self_pene": selfp,
                     "total": loss}  # fmt: skip
            for k, v in terms.items():
                history.setdefault(k, []).append(float(v.detach().mean()))
        if on_step is not None:
            on_step((step + 1) / cfg.steps)
    return {"global_orient": go.detach(), "transl": tr.detach(), "hand_pose": pose.detach()}


# ------------------------------------------------------------------------------------ ranking


def posed_hands(layer: Any, params: dict[str, torch.Tensor]) -> HandOutput:
    """The hands of candidate parameters (``global_orient`` (M, 3), ``hand_pose`` (M, P),
    ``transl`` (M, 3)), without gradients."""
    with torch.no_grad():
        return layer(
            global_orient=params["global_orient"],
            hand_pose=pose_argument(layer, params["hand_pose"]),
            transl=params["transl"],
        )


def evaluate_candidates(
    obj: GraspObject,
    layer: Any,
    params: dict[str, torch.Tensor],
    g_unit: np.ndarray,
    cfg: SynthConfig,
) -> tuple[HandOutput, list[dict[str, Any]]]:
    """Final hand, per candidate: energies and the QP part forces (maps: ``assess.add_maps``)."""
    out = posed_hands(layer, params)
    return out, assess_hands(obj, out, g_unit, cfg, maps=False)


def hold_checked_order(
    obj: GraspObject,
    out: HandOutput,
    recs: list[dict[str, Any]],
    order: list[int],
    n: int,
    g_unit: np.ndarray,
    cfg: SynthConfig,
    progress: Callable[[float], None] | None = None,
) -> list[int]:
    """Re-rank candidates (given best first by score) by a MuJoCo hold test (:mod:`.hold_check`).

    Candidates are tested in score order, at most ``hold_check_max`` per returned grasp, stopping
    once ``n`` have held under the request's gravity (also for ``hold_check_long_s`` when that is
    set, and in all six axis directions when ``hold_check_six``) without a hand vertex deeper than
    ``hold_check_max_depth_mm`` (the distinction test's 5 mm). Tested ones come first: held before
    not held, within that depth before deeper, then more of the six directions held, then held
    the longer time before not, then the score; untested ones follow in score order. Each
    record's energies get ``hold_tested`` (1 or 0), ``hold_held``, ``hold_disp_cm``,
    ``hold_six_held`` (-1 untested), ``hold_long_held`` (-1 untested or not asked for) and
    ``hold_check_s``. ``progress`` gets the share of the most tests this call may run, after each.
    """
    from forcegrasp.model.optimize.hold_check import hold_test

    parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
    limit = min(len(order), max(n, n * cfg.hold_check_max))
    tested: list[tuple[tuple[float, ...], int]] = []
    good = 0
    for i in order[:limit]:
        res = hold_test(
            out.mesh(i), obj.mesh, parts, g_unit, duration_s=cfg.hold_check_s,
            six=cfg.hold_check_six, gravity_mps2=cfg.gravity_mps2,
            six_duration_s=cfg.hold_check_six_s,
        )  # fmt: skip
        long_held, long_s = res.held, 0.0
        if res.held and cfg.hold_check_long_s is not None:
            long = hold_test(
                out.mesh(i), obj.mesh, parts, g_unit, duration_s=cfg.hold_check_long_s,
                gravity_mps2=cfg.gravity_mps2,
            )  # fmt: skip
            long_held, long_s = long.held, long.seconds
        e = recs[i]["energies"]
        e.update(
            hold_held=float(res.held),
            hold_disp_cm=float(min(res.displacement_cm, 1e3)),
            hold_six_held=float(res.six_held if res.six_run else (0 if cfg.hold_check_six else -1)),
            hold_long_held=float(long_held) if cfg.hold_check_long_s is not None else -1.0,
            hold_check_s=float(res.seconds + long_s),
        )
        e["hold_tested"] = 1.0
        tested.append((hold_key(e, cfg), i))
        if progress is not None:
            progress(len(tested) / limit)
        if (
            res.held and long_held and not too_deep(e, cfg)
            and (not cfg.hold_check_six or res.six_held == 6)
        ):  # fmt: skip
            good += 1
            if good >= n:
                break
    done = {i for _, i in tested}
    for i in order:
        if i not in done:
            recs[i]["energies"].update(
                hold_held=0.0, hold_disp_cm=float("nan"), hold_six_held=-1.0,
                hold_long_held=-1.0, hold_check_s=0.0, hold_tested=0.0,
            )  # fmt: skip
    return [i for _, i in sorted(tested)] + [i for i in order if i not in done]


def score_order(recs: list[dict[str, Any]]) -> list[int]:
    """Candidate indices best first by ``energies["score"]`` (ties by index)."""
    return sorted(range(len(recs)), key=lambda i: (recs[i]["energies"]["score"], i))


def checked_ranking(
    obj: GraspObject,
    out: HandOutput,
    g_unit: np.ndarray,
    n: int,
    cfg: SynthConfig,
    progress: Callable[[float], None] | None = None,
) -> tuple[list[int], list[dict[str, Any]]]:
    """The checked ranking of any batch of hands ``out`` (B grasps of ``obj``, canonical frame),
    wherever they came from: each assessed as the synthesizer assesses its candidates
    (``assess.assess_hands``: the QP score with its opposition and tray penalties), ordered by
    score, then re-ranked by the MuJoCo hold test (``hold_checked_order`` under ``cfg``, until
    ``n`` have held). ``g_unit`` (3,) unit gravity. Returns the order over the B hands and their
    records (``energies`` with the score and the ``hold_*`` read-outs; no maps). ``progress`` gets
    the share of the hold tests run (as ``hold_checked_order``)."""
    recs = assess_hands(obj, out, g_unit, cfg, maps=False)
    order = hold_checked_order(obj, out, recs, score_order(recs), n, g_unit, cfg, progress)
    return order, recs


def too_deep(e: dict[str, float], cfg: SynthConfig) -> bool:
    """A candidate (its energies) deeper than the distinction test allows
    (``hold_check_max_depth_mm``, 5 mm): it cannot count as held there."""
    return e["max_depth_mm"] >= cfg.hold_check_max_depth_mm


def hold_key(e: dict[str, float], cfg: SynthConfig) -> tuple[float, ...]:
    """The hold check's ranking key of a tested candidate's energies (smaller first): held, within
    the depth limit, more of the six directions, held the longer time, then the score."""
    return (
        0.0 if e["hold_held"] else 1.0, float(too_deep(e, cfg)),
        -float(max(e["hold_six_held"], 0.0)),
        float(e["hold_long_held"] == 0.0 or not e["hold_held"]), e["score"],
    )  # fmt: skip


def _held_count(recs: list[dict[str, Any]], cfg: SynthConfig) -> int:
    """Candidates that held under the request's gravity within the depth limit."""
    return sum(bool(r["energies"]["hold_held"]) and not too_deep(r["energies"], cfg) for r in recs)


def merged_hold_order(recs: list[dict[str, Any]], cfg: SynthConfig) -> list[int]:
    """The order over candidates of several checked rounds: tested ones by ``hold_key``, then the
    untested ones by score (as ``hold_checked_order`` orders one round)."""
    tested = [i for i, r in enumerate(recs) if r["energies"]["hold_tested"]]
    rest = [i for i, r in enumerate(recs) if not r["energies"]["hold_tested"]]
    return sorted(tested, key=lambda i: (hold_key(recs[i]["energies"], cfg), i)) + sorted(
        rest, key=lambda i: (recs[i]["energies"]["score"], i)
    )


def _optimise_pool(
    obj: GraspObject,
    layer: Any,
    cands: list[Candidate],
    g_unit: np.ndarray,
    cfg: SynthConfig,
    obj_pts: torch.Tensor,
    obj_nrm: torch.Tensor,
    on_step: Callable[[float], None] | None,
    bar: bool,
) -> tuple[dict[str, torch.Tensor], float]:
    """Optimise ``cands`` in batches of ``cfg.batch_size`` (then close the hands when
    ``cfg.close``). ``on_step`` gets the share of the pool done; ``bar``: a tqdm bar on stderr.
    Returns the parameters (each (M, ...)) and the closing's seconds."""
    import time

    from tqdm import tqdm

    chunks = [cands[i : i + cfg.batch_size] for i in range(0, len(cands), cfg.batch_size)]
    params_all: list[dict[str, torch.Tensor]] = []
    for ci, chunk in enumerate(
        tqdm(chunks, desc="synthesize", unit="batch", disable=not bar or len(chunks) < 2,
             file=sys.stderr)
    ):  # fmt: skip
        step = None
        if on_step is not None:

            def step(s: float, ci: int = ci, f: Callable[[float], None] = on_step) -> None:
                f((ci + s) / len(chunks))

        params_all.append(
            optimise_candidates(obj, layer, chunk, g_unit, cfg, obj_pts, obj_nrm, on_step=step)
        )
    params = {k: torch.cat([p[k] for p in params_all]) for k in params_all[0]}
    if not cfg.close:
        return params, 0.0
    t = time.perf_counter()
    from forcegrasp.model.optimize.closing import ClosingConfig, close_hand

    closed = close_hand(
        params,
        obj,
        layer,
        ClosingConfig(
            target_depth_m=cfg.close_depth_m,
            cap_depth_m=cfg.close_cap_depth_m,
            fingers=cfg.close_fingers,
        ),
    )
    params = {k: closed.params()[k] for k in ("global_orient", "transl", "hand_pose")}
    return params, time.perf_counter() - t


def _keypoints(
    obj: GraspObject, rec: dict[str, Any], gravity_mps2: np.ndarray, kp_offset_m: float = 0.005
) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
    """Keypoints by the paper's selection on the grasp's own maps (falls back to the 3 strongest
    QP part forces when the maps carry no force or the selection finds none)."""
    if rec["force"].sum() > 0:
        ks = select_keypoints_for(obj, rec["contact"], rec["part"], rec["force"], gravity_mps2)
        parts = np.asarray(ks.parts, dtype=np.int64)
        if parts.size:
            return (
                ks,
                parts,
                np.asarray(ks.targets, dtype=np.float64).reshape(-1, 3),
                np.asarray(ks.forces, dtype=np.float64).reshape(-1),
            )
    pf = rec["part_force"]
    order = np.argsort(-pf)[:3]
    order = order[pf[order] > 0]
    pts = rec["part_points"][order] + kp_offset_m * rec["part_normals"][order]
    return None, order.astype(np.int64), pts, pf[order]


def synthesize(
    obj: GraspObject,
    n: int,
    gravity: tuple[float, float, float] | np.ndarray = (0.0, 0.0, -1.0),
    seed: int = 0,
    config: SynthConfig | None = None,
    *,
    layer: Any = None,
    progress: bool | Callable[[float], None] = True,
) -> SynthesisResult:
    """``n`` physics-only grasps of ``obj`` (canonical frame) under gravity direction ``gravity``.

    Args:
        obj: the object (canonical frame, metres).
        n: grasps to return (>= 1).
        gravity: (3,) gravity direction in the canonical frame (normalised here).
        seed: seeds the candidates; the result is deterministic for a seed.
        config: :class:`SynthConfig`.
        layer: hand layer (default ``HandLayer.default()``).
        progress: True: a tqdm bar on stderr over candidate batches; a callable: called with the
            share of the work done in [0, 1] after every optimisation step and after the ranking
            (an exception it raises stops the synthesis: how a cancelled job ends promptly).

    Returns:
        :class:`SynthesisResult` (best first by ``energies["score"]``).
    """
    import time

    cfg = config or SynthConfig()
    if n < 1:
        raise ValueError("n must be >= 1")
    g_unit = np.asarray(gravity, dtype=np.float64).reshape(3)
    gn = float(np.linalg.norm(g_unit))
    if not np.isfinite(gn) or gn < 1e-9:
        raise ValueError(f"gravity must be a non-zero finite 3-vector; got {gravity!r}")
    g_unit = g_unit / gn
    if layer is None:
        from forcegrasp.model.hand import HandLayer

        layer = HandLayer.default()
    check_layer(layer)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    m = cfg.pool_size(n)
    cands = make_candidates(obj, layer, m, -g_unit, cfg, rng)
    obj_pts = torch.as_tensor(obj.points, dtype=torch.float32)
    obj_nrm = torch.as_tensor(obj.normals, dtype=torch.float32)
    report = progress if callable(progress) else None
    on_step = progress_span(report, 0.0, 0.95)  # optimisation is the bulk of the time

    bar = report is None and bool(progress)
    params, t_close = _optimise_pool(obj, layer, cands, g_unit, cfg, obj_pts, obj_nrm, on_step, bar)
    t1 = time.perf_counter()
    out, recs = evaluate_candidates(obj, layer, params, g_unit, cfg)
    if report is not None:
        report(0.96)  # each stage end is also where a cancelled job stops
    order = score_order(recs)
    t_check = time.perf_counter()
    t_retry = 0.0
    if cfg.hold_check:
        on_check = progress_span(report, 0.96, 0.98)
        order = hold_checked_order(obj, out, recs, order, n, g_unit, cfg, on_check)
        t_check = time.perf_counter() - t_check
        rounds = 1
        while rounds < cfg.hold_check_rounds and _held_count(recs, cfg) < n:
            # Too few held: a fresh pool (the seed's generator goes on), optimised and checked the
            # same way; the ranking then runs over every round's candidates.
            t_r = time.perf_counter()
            more = make_candidates(obj, layer, m, -g_unit, cfg, rng)
            step = None if report is None else (lambda s, r=report: r(0.98))
            p_more, _ = _optimise_pool(obj, layer, more, g_unit, cfg, obj_pts, obj_nrm, step, False)
            _, r_more = checked_ranking(obj, posed_hands(layer, p_more), g_unit, n, cfg)
            cands, recs = cands + more, recs + r_more
            params = {k: torch.cat([params[k], p_more[k]]) for k in params}
            rounds += 1
            t_retry += time.perf_counter() - t_r
        if rounds > 1:
            out = posed_hands(layer, params)
            order = merged_hold_order(recs, cfg)
        if report is not None:
            report(0.99)
    else:
        t_check = 0.0
    m = len(cands)
    order = order[:n]
    for i in order:
        add_maps(obj, out.vertices[i], out.parts, recs[i])
    sel = torch.tensor(order)
    hand = posed_hands(layer, {k: v[sel] for k, v in params.items()})
    grasps = []
    for i in order:
        rec = recs[i]
        ks, kp_parts, kp_pts, kp_f = _keypoints(obj, rec, g_unit * cfg.gravity_mps2)
        grasps.append(
            SynthGrasp(
                global_orient=params["global_orient"][i].numpy().astype(np.float64),
                hand_pose=params["hand_pose"][i].numpy().astype(np.float64),
                betas=np.zeros(10),
                transl=params["transl"][i].numpy().astype(np.float64),
                grasp_type=cands[i].grasp_type,
                contact=rec["contact"],
                part=rec["part"],
                force=rec["force"],
                keypoint_parts=kp_parts,
                keypoint_points=kp_pts,
                keypoint_forces=kp_f,
                energies=rec["energies"],
                keypoints=ks,
            )
        )
    t2 = time.perf_counter()
    if report is not None:
        report(1.0)
    return SynthesisResult(
        hand=hand,
        grasps=grasps,
        candidates=m,
        timings={
            "optimise_s": t1 - t0 - t_close,
            "close_s": t_close,
            "rank_s": t2 - t1 - t_check - t_retry,
            "check_s": t_check,
            "retry_s": t_retry,
            "total_s": t2 - t0,
        },
    )


__all__ = ["SynthGrasp", "SynthesisResult", "synthesize"]
