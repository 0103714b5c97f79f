"""What the service and the CLI call: grasp generation by a registered method, the stability scores,
and force labelling, with every result brought back into the caller's frame.

Frames. A ``GraspObject`` lives in its canonical frame (metres, centre of mass at the origin,
gravity -z); ``obj.to_input`` (4, 4) maps it to the caller's frame *in metres* (the caller's axes and
origin; ``obj.scale_to_metres`` converts the caller's units to metres). Methods work canonically;
``generate`` converts their hands with ``HandLayer.transform_params(..., T=obj.to_input)`` and their
points with ``to_input``. Caller-frame hands (``/v1/stability``, ``/v1/labels``) come in through
``hands_to_canonical``, the inverse.

Methods register by name in the one registry (``forcegrasp.model.methods.registry``, re-exported
here: ``register_method``, ``get_method``, ``method_names``, ``load_methods``), which the HO3D
benchmark reads too; the built-in adapters live in ``forcegrasp.model.methods``. ``load_methods`` loads each method's models once (the
service calls it at start).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from forcegrasp.model.gravity import STANDARD_GRAVITY_MPS2
from forcegrasp.model.hand.batch import forward_stacked
from forcegrasp.model.hand.types import HandOutput
from forcegrasp.model.methods.base import (
    CanonicalGrasps,
    GenerationFailed,
    GraspMethod,
    MethodUnavailable,
    Progress,
    hand_layer,
    progress_span,
    set_hand_layer,
)
from forcegrasp.model.methods.registry import (
    DEFAULT_METHOD,
    UnknownMethod,
    get_method,
    load_methods,
    method_names,
    register_method,
    unregister_method,
)
from forcegrasp.model.objects.types import GraspObject

__all__ = [
    "CanonicalGrasps",
    "GenerationFailed",
    "GenerationResult",
    "GraspMethod",
    "GraspResult",
    "HandPose",
    "MethodUnavailable",
    "Scores",
    "UnknownMethod",
    "capabilities",
    "generate",
    "get_method",
    "hand_layer",
    "hands_to_canonical",
    "label_hands",
    "load_methods",
    "method_names",
    "register_method",
    "score_hands",
    "set_hand_layer",
    "unregister_method",
    "use_hand",
]


# ----------------------------------------------------------------------------- result dataclasses


@dataclass
class HandPose:
    """MANO-format parameters of one hand. Shapes: (3,), (45,), (10,), (3,); radians, metres."""

    global_orient: np.ndarray
    hand_pose: np.ndarray
    betas: np.ndarray
    transl: np.ndarray
    model: str = "anny-open-right"


@dataclass
class Scores:
    """The evaluation suite's scores of one grasp; ``None`` for a metric whose run failed."""

    displacement_cm: float | None
    stable: bool
    six_direction_success: bool | None
    penetration_depth_mm: float | None
    penetration_volume_cm3: float | None
    in_contact: bool | None
    displacement_1s_cm: float | None = None
    distinction: bool | None = None
    errors: dict[str, str] = field(default_factory=dict)


@dataclass
class GraspResult:
    """One grasp in the caller's frame (metres). Shapes: joints (21, 3); keypoints (K,), (K, 3);
    maps (N, 3) points and (N,) values; vertices (V, 3) the posed hand (``return_mesh``)."""

    hand: HandPose
    joints: np.ndarray
    vertices: np.ndarray | None = None
    keypoint_parts: np.ndarray | None = None
    keypoint_points: np.ndarray | None = None
    keypoint_forces: np.ndarray | None = None
    map_points: np.ndarray | None = None
    contact: np.ndarray | None = None
    part: np.ndarray | None = None
    force: np.ndarray | None = None
    energies: dict[str, float] = field(default_factory=dict)
    scores: Scores | None = None
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class GenerationResult:
    """``gravity``: (3,) unit gravity in the caller's frame that the grasps were made for."""

    method: str
    gravity: np.ndarray
    grasps: list[GraspResult]
    timings: dict[str, float]
    canonical: CanonicalGrasps | None = field(default=None, repr=False)


def capabilities() -> dict[str, str | None]:
    """Whether the scores (``model.evaluate``) and force labels (``model.labelling``) can run:
    name -> None when available, else why not. Imports them once (the service calls it at start)."""
    out: dict[str, str | None] = {}
    try:
        from forcegrasp.model.evaluate import score_grasps  # noqa: F401

        out["scores"] = None
    except Exception as e:
        out["scores"] = f"unavailable: {type(e).__name__}: {e}"
    try:
        from forcegrasp.model.labelling import label_grasp  # noqa: F401

        out["labels"] = None
    except Exception as e:
        out["labels"] = f"unavailable: {type(e).__name__}: {e}"
    return out


def use_hand(mano_path: Any = None) -> str:
    """Serve the MANO file at ``mano_path`` (``HandLayer.from_mano``, MANO's full 45-d pose, flat
    hand mean), or the default open hand when None. Returns the hand model's name."""
    from forcegrasp.model.hand import HandLayer

    set_hand_layer(HandLayer.from_mano(mano_path) if mano_path is not None else None)
    return str(hand_layer().name)


def _np(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


# ---------------------------------------------------------------------------------------- frames


def canonical_gravity(obj: GraspObject, gravity: Sequence[float] | None) -> np.ndarray:
    """(3,) unit gravity in the canonical frame for ``gravity`` given in the caller's frame
    (None: the object's own, i.e. (0, 0, -1))."""
    g = np.asarray(obj.gravity_input if gravity is None else gravity, dtype=np.float64)
    norm = float(np.linalg.norm(g))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError("gravity must be a finite non-zero 3-vector")
    r = np.asarray(obj.to_input, dtype=np.float64)[:3, :3]
    return r.T @ (g / norm)


def _points_to_caller(obj: GraspObject, p: np.ndarray) -> np.ndarray:
    """(..., 3) canonical metres -> caller axes and origin, metres."""
    t = np.asarray(obj.to_input, dtype=np.float64)
    return np.asarray(p, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]


def _transform_hand(layer: Any, hand: HandOutput | HandPose, t: np.ndarray) -> list[HandPose]:
    """Apply the rigid (4, 4) ``t`` to a batch of hands; betas and finger pose are unchanged."""
    if isinstance(hand, HandPose):
        go = torch.as_tensor(hand.global_orient, dtype=torch.float32)[None]
        tr = torch.as_tensor(hand.transl, dtype=torch.float32)[None]
        be = torch.as_tensor(hand.betas, dtype=torch.float32)[None]
        hp = torch.as_tensor(hand.hand_pose, dtype=torch.float32)[None]
        model = hand.model
    else:
        go, tr, be, hp, model = (
            hand.global_orient,
            hand.transl,
            hand.betas,
            hand.hand_pose,
            hand.model,
        )
    tt = torch.as_tensor(t, dtype=torch.float32)
    with torch.no_grad():
        go2, tr2 = layer.transform_params(go.detach(), tr.detach(), be.detach(), tt)
    return [
        HandPose(
            global_orient=_np(go2[i]).astype(np.float64),
            hand_pose=_np(hp[i]).astype(np.float64),
            betas=_np(be[i]).astype(np.float64),
            transl=_np(tr2[i]).astype(np.float64),
            model=model,
        )
        for i in range(go2.shape[0])
    ]


def hands_to_canonical(obj: GraspObject, hands: Sequence[HandPose]) -> HandOutput:
    """Caller-frame hands (metres) -> one batched ``HandOutput`` in the object's canonical frame."""
    layer = hand_layer()
    for h in hands:
        if h.model != layer.name:
            raise ValueError(
                f"hand model {h.model!r} is not served here (this service: {layer.name!r})"
            )
    inv = np.linalg.inv(np.asarray(obj.to_input, dtype=np.float64))
    canon = [_transform_hand(layer, h, inv)[0] for h in hands]
    return forward_stacked(layer, [vars(h) for h in canon])


# ------------------------------------------------------------------------------------ generation


def generate(
    obj: GraspObject,
    n: int,
    gravity: Sequence[float] | None = None,
    seed: int = 0,
    method: str = DEFAULT_METHOD,
    return_maps: bool = False,
    score: bool = False,
    progress: Progress | None = None,
    return_mesh: bool = False,
) -> GenerationResult:
    """``n`` grasps of ``obj`` by the registered ``method``, in the caller's frame.

    Args:
        obj: the object (from ``load_object``).
        n: number of grasps, >= 1.
        gravity: (3,) direction in the caller's frame; None: the one ``obj`` was loaded with.
        seed: the method's seed (same seed, same grasps).
        method: a registered method name (``method_names()``).
        return_maps: include the per-point maps (when the method produces them).
        score: run ``score_hands`` on every grasp.
        return_mesh: fill each grasp's ``vertices`` (V, 3), caller's frame, metres.
        progress: called with a fraction in [0, 1] as the work goes (per optimisation step for
            ``physics``; the synthesis takes [0, 0.9] when ``score``, the scores the rest). An
            exception it raises stops the generation.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    t0 = time.perf_counter()
    m = get_method(method)
    g = canonical_gravity(obj, gravity)
    syn_progress = progress_span(progress, 0.0, 0.9) if score else progress
    canon = m.synthesize(obj, n, g, seed, syn_progress)
    t_syn = time.perf_counter() - t0
    layer = hand_layer()
    hands = _transform_hand(layer, canon.hand, np.asarray(obj.to_input))
    joints = _points_to_caller(obj, _np(canon.hand.joints).astype(np.float64))
    verts = _points_to_caller(obj, _np(canon.hand.vertices)) if return_mesh else None
    grasps: list[GraspResult] = []
    for i, h in enumerate(hands):
        gr = GraspResult(hand=h, joints=joints[i], vertices=None if verts is None else verts[i])
        if canon.keypoint_points is not None:
            gr.keypoint_points = _points_to_caller(obj, canon.keypoint_points[i])
            gr.keypoint_parts = (
                canon.keypoint_parts[i] if canon.keypoint_parts is not None else None
            )
            gr.keypoint_forces = (
                canon.keypoint_forces[i] if canon.keypoint_forces is not None else None
            )
        if return_maps and canon.contact is not None:
            gr.map_points = _points_to_caller(obj, obj.points)
            gr.contact = canon.contact[i]
            gr.part = canon.part[i] if canon.part is not None else None
            gr.force = canon.force[i] if canon.force is not None else None
        gr.energies = dict(canon.energies[i]) if canon.energies else {}
        gr.timings["synthesis_s"] = t_syn / n
        grasps.append(gr)
    timings = {"synthesis_s": t_syn}
    if score:
        t1 = time.perf_counter()
        scores = score_hands(obj, canon.hand, gravity=gravity)
        t_score = time.perf_counter() - t1
        for gr, s in zip(grasps, scores, strict=True):
            gr.scores = s
            gr.timings["score_s"] = t_score / n
        timings["score_s"] = t_score
    if progress is not None:
        progress(1.0)
    timings["total_s"] = time.perf_counter() - t0
    r = np.asarray(obj.to_input, dtype=np.float64)[:3, :3]
    return GenerationResult(
        method=method, gravity=r @ g, grasps=grasps, timings=timings, canonical=canon
    )


# -------------------------------------------------------------------------------------- scoring


def score_hands(
    obj: GraspObject, hand: HandOutput, gravity: Sequence[float] | None = None
) -> list[Scores]:
    """The evaluation suite's scores (``evaluate.score_grasps``) of each hand of the batch.

    ``hand`` is in the canonical frame, where gravity is -z: the object was loaded with the
    caller's gravity, so ``gravity`` is only checked to agree with it.
    """
    from forcegrasp.model.evaluate import score_grasps

    if gravity is not None:
        g = canonical_gravity(obj, gravity)
        if float(g[2]) > -0.999:
            raise ValueError("score_hands: gravity differs from the one the object was loaded with")
    out: list[Scores] = []
    for s in score_grasps(hand, obj, metrics=SCORE_METRICS):
        errors = {}
        if s.displacement_reason:
            errors["displacement"] = str(s.displacement_reason)
        if s.six_direction_reason:
            errors["six_direction"] = str(s.six_direction_reason)
        out.append(
            Scores(
                displacement_cm=_finite(s.displacement_cm),
                stable=bool(s.stable),
                six_direction_success=None if s.six_direction_reason else bool(s.six_direction),
                penetration_depth_mm=_finite(s.penetration_depth_mm),
                penetration_volume_cm3=_finite(s.penetration_volume_cm3),
                in_contact=bool(s.in_contact),
                displacement_1s_cm=_finite(s.displacement_1s_cm),
                distinction=bool(s.distinction),
                errors=errors,
            )
        )
    return out


SCORE_METRICS = ("displacement", "six_direction", "volume")


def _finite(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------------------------ labelling


@dataclass
class ContactOut:
    """One contact in the caller's frame (metres, newtons). frame (3, 3): rows normal, t1, t2."""

    point: np.ndarray
    frame: np.ndarray
    normal_force: float
    friction: np.ndarray
    part: int


@dataclass
class LabelOut:
    stable: bool
    displacement_m: float | None
    contacts: list[ContactOut]
    params: dict[str, Any]


def label_hands(
    obj: GraspObject,
    hand: HandOutput,
    gravity: Sequence[float] | None = None,
    progress: Progress | None = None,
) -> list[LabelOut]:
    """Force labels (``labelling.label_grasp``) of each hand of the batch, in the caller's frame."""
    from forcegrasp.model.labelling import label_grasp

    g_mps2 = canonical_gravity(obj, gravity) * STANDARD_GRAVITY_MPS2
    layer = hand_layer()
    r = np.asarray(obj.to_input, dtype=np.float64)[:3, :3]
    out: list[LabelOut] = []
    b = hand.batch_size
    for i in range(b):
        one = _slice_hand(hand, i)
        lab = label_grasp(one, obj, gravity_mps2=g_mps2, layer=layer)
        contacts = [
            ContactOut(
                point=_points_to_caller(obj, np.asarray(c.point)),
                frame=np.asarray(c.frame, dtype=np.float64) @ r.T,
                normal_force=float(c.normal_force),
                friction=np.asarray(c.friction, dtype=np.float64),
                part=int(c.part),
            )
            for c in lab.contacts
        ]
        disp = float(lab.displacement_m)
        out.append(
            LabelOut(
                stable=bool(lab.stable),
                displacement_m=disp if math.isfinite(disp) else None,
                contacts=contacts,
                params=_jsonable(getattr(lab, "params", {}) or {}),
            )
        )
        if progress is not None:
            progress((i + 1) / b)
    return out


def _slice_hand(hand: HandOutput, i: int) -> HandOutput:
    return HandOutput(
        vertices=hand.vertices[i : i + 1],
        joints=hand.joints[i : i + 1],
        global_orient=hand.global_orient[i : i + 1],
        hand_pose=hand.hand_pose[i : i + 1],
        betas=hand.betas[i : i + 1],
        transl=hand.transl[i : i + 1],
        faces=hand.faces,
        faces_sealed=hand.faces_sealed,
        parts=hand.parts,
        model=hand.model,
    )


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if hasattr(x, "__dataclass_fields__"):
        return {k: _jsonable(getattr(x, k)) for k in x.__dataclass_fields__}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray | torch.Tensor):
        return _jsonable(_np(x).tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
