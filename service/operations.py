"""What each route and job does, over validated parameters: load the mesh, call
``forcegrasp.model.pipeline``, and convert its results to the wire models. No physics here."""

from __future__ import annotations

import inspect
import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from forcegrasp import api, encoding
from forcegrasp.service.errors import ApiError, mesh_error

log = logging.getLogger("forcegrasp.service")


def _lists(a: Any) -> Any:
    return np.asarray(a, dtype=np.float64).tolist()


def load_mesh(
    data: bytes,
    fmt: str,
    gravity: list[float],
    units: str,
    *,
    max_faces: int,
    name: str | None = None,
) -> Any:
    """``load_object`` on uploaded bytes; a ``MeshError`` becomes a 422 with its code."""
    from forcegrasp.model.objects import MeshError, load_object

    if not data:
        raise ApiError(422, "empty_mesh", "the mesh file is empty")
    kwargs: dict[str, Any] = {"file_type": fmt, "gravity": tuple(gravity), "units": units}
    params = inspect.signature(load_object).parameters
    if "max_faces" in params:
        kwargs["max_faces"] = max_faces
    if "name" in params and name:
        kwargs["name"] = name
    try:
        obj = load_object(data, **kwargs)
    except MeshError as e:
        raise mesh_error(e) from e
    except MemoryError as e:
        raise ApiError(413, "too_many_faces", "the mesh needs more memory than allowed") from e
    except Exception as e:
        # A parser failure the loader did not classify: still the upload's fault, not a crash.
        log.warning("load_object raised %s: %s", type(e).__name__, e)
        raise ApiError(400, "corrupt_mesh", f"the mesh cannot be read ({type(e).__name__})") from e
    if len(obj.mesh.faces) > max_faces:
        raise ApiError(
            413, "too_many_faces", f"{len(obj.mesh.faces)} faces; the limit is {max_faces}"
        )
    return obj


def object_info(obj: Any) -> api.ObjectInfo:
    g = np.asarray(obj.gravity_input, dtype=np.float64)
    return api.ObjectInfo(
        name=str(obj.name),
        units_detected=obj.units_detected,
        scale_applied=float(obj.scale_to_metres),
        extents_m=_lists(obj.extents_m),
        vertex_count=len(obj.mesh.vertices),
        face_count=len(obj.mesh.faces),
        content_hash=str(obj.content_hash),
        gravity=_lists(g / np.linalg.norm(g)),
        watertight=bool(obj.watertight),
        face_count_input=int(obj.faces_input),
        repairs={k: v for k, v in obj.repairs.items() if k != "watertight"},
    )


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def scores_to_api(s: Any) -> api.StabilityScores:
    return api.StabilityScores(
        displacement_cm=_finite_or_none(s.displacement_cm),
        stable=bool(s.stable),
        six_direction_success=s.six_direction_success,
        penetration_depth_mm=_finite_or_none(s.penetration_depth_mm),
        penetration_volume_cm3=_finite_or_none(s.penetration_volume_cm3),
        in_contact=s.in_contact,
        displacement_1s_cm=_finite_or_none(s.displacement_1s_cm),
        distinction=s.distinction,
        errors=dict(s.errors),
    )


def hand_to_api(h: Any) -> api.HandParams:
    return api.HandParams(
        model=h.model,
        global_orient=_lists(h.global_orient),
        hand_pose=_lists(h.hand_pose),
        betas=_lists(h.betas),
        transl=_lists(h.transl),
    )


def mesh_to_api(vertices: Any) -> api.GraspMesh:
    """(V, 3) metres -> the wire's base64 little-endian float32 (``forcegrasp.encoding``)."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    return api.GraspMesh(vertices=encoding.encode(v.tobytes(), "float32"), shape=list(v.shape))


_HAND_MODEL: list[tuple[Any, api.HandModel]] = []  # (the layer it describes, its answer)


def hand_model() -> api.HandModel:
    """``GET /v1/hand``: the served hand layer's faces, parts and names (built once per layer)."""
    from forcegrasp.model import pipeline
    from forcegrasp.model.hand import KEYPOINT_NAMES, PART_NAMES

    layer = pipeline.hand_layer()
    if _HAND_MODEL and _HAND_MODEL[0][0] is layer:
        return _HAND_MODEL[0][1]
    faces = np.ascontiguousarray(layer.faces.cpu().numpy(), dtype="<i4")
    parts = np.ascontiguousarray(layer.parts.cpu().numpy(), dtype=np.uint8)
    out = api.HandModel(
        model=layer.name,
        num_vertices=int(layer.num_vertices),
        num_faces=int(faces.shape[0]),
        faces=encoding.encode(faces.tobytes(), "int32"),
        faces_shape=list(faces.shape),
        parts=encoding.encode(parts.tobytes(), "uint8"),
        part_names=list(PART_NAMES),
        joint_names=list(KEYPOINT_NAMES),
        tip_vertex_ids=[int(i) for i in layer.tip_vertex_ids.tolist()],
        num_betas=int(layer.num_betas),
    )
    _HAND_MODEL[:] = [(layer, out)]
    return out


def grasp_to_api(g: Any) -> api.Grasp:
    kp = None
    if g.keypoint_points is not None:
        k = len(g.keypoint_points)
        kp = api.Keypoints(
            parts=[
                int(x) for x in (g.keypoint_parts if g.keypoint_parts is not None else [-1] * k)
            ],
            points=_lists(g.keypoint_points),
            forces=_lists(g.keypoint_forces if g.keypoint_forces is not None else [0.0] * k),
        )
    maps = None
    if g.contact is not None and g.map_points is not None:
        n = len(g.contact)
        maps = api.ContactMaps(
            points=_lists(g.map_points),
            contact=_lists(g.contact),
            part=[int(x) for x in (g.part if g.part is not None else [0] * n)],
            force=_lists(g.force if g.force is not None else [0.0] * n),
        )
    return api.Grasp(
        hand=hand_to_api(g.hand),
        joints=_lists(g.joints),
        keypoints=kp,
        energies={k: float(v) for k, v in g.energies.items() if math.isfinite(float(v))},
        maps=maps,
        stability=scores_to_api(g.scores) if g.scores is not None else None,
        mesh=mesh_to_api(g.vertices) if g.vertices is not None else None,
        timings=dict(g.timings),
    )


def _pipeline_call(fn: Callable[[], Any]) -> Any:
    """Map the pipeline's input errors to 4xx (anything else is a real 500 / failed job)."""
    from forcegrasp.model import pipeline

    try:
        return fn()
    except pipeline.UnknownMethod as e:
        raise ApiError(422, "unknown_method", str(e)) from e
    except pipeline.MethodUnavailable as e:
        raise ApiError(503, "method_unavailable", str(e)) from e
    except pipeline.GenerationFailed as e:
        raise ApiError(422, "generation_failed", str(e)) from e


def generate_response(obj: Any, res: Any) -> api.GenerateResponse:
    """The wire answer of ``pipeline.generate``'s result ``res`` for ``obj`` (route, job and CLI)."""
    return api.GenerateResponse(
        method=res.method,
        gravity=_lists(res.gravity),
        object=object_info(obj),
        grasps=[grasp_to_api(g) for g in res.grasps],
        hand_model=res.grasps[0].hand.model if res.grasps else None,
        timings=dict(res.timings),
    )


def run_generation(obj: Any, params: api.GenerateParams, progress: Any = None) -> Any:
    """``pipeline.generate`` with a request's parameters (the pipeline's own exceptions pass)."""
    from forcegrasp.model import pipeline

    return pipeline.generate(
        obj,
        params.n,
        gravity=params.gravity,
        seed=params.seed,
        method=params.method,
        return_maps=params.return_maps,
        score=params.score,
        progress=progress,
        return_mesh=params.return_mesh,
    )


def generate(obj: Any, params: api.GenerateParams, progress: Any = None) -> api.GenerateResponse:
    res = _pipeline_call(lambda: run_generation(obj, params, progress))
    return generate_response(obj, res)


def _canonical_hands(obj: Any, hands: list[api.HandParams]) -> Any:
    from forcegrasp.model import pipeline

    poses = [
        pipeline.HandPose(
            global_orient=np.asarray(h.global_orient),
            hand_pose=np.asarray(h.hand_pose),
            betas=np.asarray(h.betas),
            transl=np.asarray(h.transl),
            model=h.model,
        )
        for h in hands
    ]
    try:
        return pipeline.hands_to_canonical(obj, poses)
    except ValueError as e:
        raise ApiError(422, "unknown_hand_model", str(e)) from e


def stability(obj: Any, params: api.StabilityParams) -> api.StabilityResponse:
    import time

    from forcegrasp.model import pipeline

    t0 = time.perf_counter()
    hand = _canonical_hands(obj, params.hands)
    scores = pipeline.score_hands(obj, hand, gravity=params.gravity)
    return api.StabilityResponse(
        object=object_info(obj),
        results=[scores_to_api(s) for s in scores],
        timings={"score_s": time.perf_counter() - t0},
    )


def labels(obj: Any, params: api.LabelParams, progress: Any = None) -> api.LabelResult:
    from forcegrasp.model import pipeline

    hand = _canonical_hands(obj, params.hands)
    outs = pipeline.label_hands(obj, hand, gravity=params.gravity, progress=progress)
    return api.LabelResult(
        object=object_info(obj),
        labels=[
            api.HandLabel(
                stable=o.stable,
                displacement_cm=None if o.displacement_m is None else 100.0 * o.displacement_m,
                contacts=[
                    api.ContactLabel(
                        point=_lists(c.point),
                        frame=_lists(c.frame),
                        normal_force=float(c.normal_force),
                        friction=_lists(c.friction),
                        part=int(c.part),
                    )
                    for c in o.contacts
                ],
                params=o.params,
            )
            for o in outs
        ],
    )
