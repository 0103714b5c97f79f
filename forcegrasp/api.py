"""Wire models shared by the service and the client: pydantic only, no torch, no physics.

Frames and units on the wire: every position (hand translation, joints, keypoints, map points,
contact points) is in the caller's frame (the axes and origin of the mesh file the caller sent)
expressed in metres. When a mesh was given in millimetres, multiply the caller's coordinates by
``object.scale_applied`` to get the frame the hand lives in; ``object.scale_applied`` is 1.0 for a
metre mesh. Rotations are axis-angle in radians, forces in newtons.

Meshes: ``params.return_mesh`` adds each grasp's posed hand vertices as ``Grasp.mesh``
(``GraspMesh``: base64 of little-endian float32 (V, 3), in that same caller's frame and metres as
``hand`` and ``joints``); ``GET /v1/hand`` gives the faces, the part of each vertex and the names once
(``HandModel``). The arrays are encoded as ``forcegrasp.encoding`` describes.

Errors are always ``ErrorResponse``: a stable machine-readable ``code`` and a readable ``message``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator

from forcegrasp import encoding, meshfiles

MeshFormat = Literal["obj", "stl", "ply", "off", "glb", "gltf"]
MESH_FORMATS: tuple[str, ...] = ("obj", "stl", "ply", "off", "glb", "gltf")
Units = Literal["auto", "m", "mm"]
MAX_GRASPS_PER_REQUEST = 64
# The method a request gets when it names none (the same as ``model.methods.registry.DEFAULT_METHOD``,
# which the model side uses; a test keeps the two equal).
DEFAULT_METHOD = "force-aware"
MAX_HANDS_PER_REQUEST = 64


class _Strict(BaseModel):
    """Request models refuse unknown fields, so a typo is an error rather than a silent default."""

    model_config = ConfigDict(extra="forbid")


def _finite_vector(v: list[float], name: str, bound: float = 1e6) -> list[float]:
    if not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be finite numbers")
    if any(abs(x) > bound for x in v):
        raise ValueError(f"{name} must be within +-{bound:g}")
    return v


# Bounds that keep every simulator and solver in a sane numeric range (a hand 10 km away is still
# "far"; axis-angle beyond 4 pi radians and shape coefficients beyond +-10 are not a hand).
_ROTATION_BOUND = 4 * math.pi
_BETA_BOUND = 10.0
_TRANSL_BOUND_M = 1e4


class HandParams(_Strict):
    """One hand in MANO format (axis-angle radians, metres), in the caller's frame."""

    model: str = Field(
        "anny-open-right", max_length=64, description="hand model file the parameters are for"
    )
    global_orient: list[float] = Field(..., min_length=3, max_length=3)
    hand_pose: list[float] = Field(..., min_length=45, max_length=45)
    betas: list[float] = Field(default_factory=lambda: [0.0] * 10, min_length=10, max_length=10)
    transl: list[float] = Field(..., min_length=3, max_length=3)

    @field_validator("global_orient", "hand_pose")
    @classmethod
    def _rotation(cls, v: list[float]) -> list[float]:
        return _finite_vector(v, "axis-angle components (radians)", _ROTATION_BOUND)

    @field_validator("betas")
    @classmethod
    def _betas(cls, v: list[float]) -> list[float]:
        return _finite_vector(v, "betas", _BETA_BOUND)

    @field_validator("transl")
    @classmethod
    def _transl(cls, v: list[float]) -> list[float]:
        return _finite_vector(v, "transl (metres)", _TRANSL_BOUND_M)


class ErrorResponse(BaseModel):
    """The body of every error response."""

    code: str = Field(..., description="stable machine-readable error code, e.g. 'corrupt_mesh'")
    message: str = Field(..., description="what went wrong, for a person")
    details: list[dict[str, Any]] | None = Field(
        None, description="per-field problems for parameter errors"
    )


class MeshPayload(_Strict):
    """A mesh file inlined in a JSON body."""

    format: MeshFormat = Field(..., description="file format of the bytes")
    data_base64: str = Field(..., description="the file's bytes, base64 (standard alphabet)")
    name: str | None = Field(None, max_length=200, description="a label for the object")


class _ObjectParams(_Strict):
    gravity: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, -1.0],
        min_length=3,
        max_length=3,
        description="gravity direction in the mesh's frame; any non-zero length",
    )
    units: Units = Field("auto", description="units of the mesh file: auto-detected, m or mm")

    @field_validator("gravity")
    @classmethod
    def _nonzero(cls, v: list[float]) -> list[float]:
        _finite_vector(v, "gravity")
        if math.sqrt(sum(x * x for x in v)) < 1e-9:
            raise ValueError("gravity must have a non-zero length")
        return v


class GenerateParams(_ObjectParams):
    """Parameters of ``POST /v1/grasps`` (the multipart ``params`` field, or the JSON body)."""

    n: int = Field(8, ge=1, le=MAX_GRASPS_PER_REQUEST, description="number of grasps")
    seed: int = Field(0, ge=0, le=2**31 - 1)
    method: str = Field(DEFAULT_METHOD, max_length=64, description="registered generation method")
    return_maps: bool = Field(False, description="include per-point contact/part/force maps")
    score: bool = Field(False, description="run the stability scores on each grasp")
    return_mesh: bool = Field(
        default=False,
        description="include each grasp's posed hand vertices (Grasp.mesh; faces: GET /v1/hand)",
    )


class GenerateRequest(GenerateParams):
    """JSON body of ``POST /v1/grasps``."""

    mesh: MeshPayload


class StabilityParams(_ObjectParams):
    """Parameters of ``POST /v1/stability``: score given hands, no generation."""

    hands: list[HandParams] = Field(..., min_length=1, max_length=MAX_HANDS_PER_REQUEST)


class StabilityRequest(StabilityParams):
    mesh: MeshPayload


class LabelParams(_ObjectParams):
    """Parameters of ``POST /v1/labels``: force labelling in simulation, queued."""

    hands: list[HandParams] = Field(..., min_length=1, max_length=MAX_HANDS_PER_REQUEST)


class LabelRequest(LabelParams):
    mesh: MeshPayload


class ObjectInfo(BaseModel):
    """What the service made of the mesh."""

    name: str
    units_detected: Literal["m", "mm"]
    scale_applied: float = Field(..., description="factor from the file's units to metres")
    extents_m: list[float] = Field(..., description="(3,) canonical-frame extents, metres")
    vertex_count: int
    face_count: int
    content_hash: str
    gravity: list[float] = Field(..., description="(3,) unit gravity in the caller's frame")
    watertight: bool | None = Field(
        None, description="whether the repaired mesh is closed and consistently wound"
    )
    face_count_input: int | None = Field(None, description="triangles in the file, before repair")
    repairs: dict[str, int | bool] = Field(
        default_factory=dict,
        description="what the loader repaired, as counts: unreferenced_vertices (many of them "
        "hint at a file cut short), merged_vertices, degenerate_faces, duplicate_faces "
        "(sliver pairs), stray_components, stray_faces, holes_filled, holes_left, "
        "winding_flipped, components",
    )


class Keypoints(BaseModel):
    """The keypoints a grasp was optimised towards (caller's frame, metres)."""

    parts: list[int] = Field(..., description="(K,) hand part id per keypoint")
    points: list[list[float]] = Field(..., description="(K, 3) target points, metres")
    forces: list[float] = Field(..., description="(K,) normal force magnitude, newtons")


class ContactMaps(BaseModel):
    """Per object sample point maps (caller's frame, metres)."""

    points: list[list[float]] = Field(..., description="(N, 3) object sample points, metres")
    contact: list[float] = Field(..., description="(N,) contact likelihood in [0, 1]")
    part: list[int] = Field(..., description="(N,) hand part id in [0, 16)")
    force: list[float] = Field(..., description="(N,) normal force, newtons")


class StabilityScores(BaseModel):
    """The evaluation suite's scores of one grasp. ``None`` marks a failed run (see ``errors``).

    ``displacement_cm``: PyBullet, GraspTTA protocol (35 steps); ``stable``: it is < 2 cm;
    ``displacement_1s_cm``: the same run at 1 s; ``six_direction_success``: held (< 2 cm in 1 s) under
    gravity along each of +-x, +-y, +-z (MuJoCo); ``distinction``: that and a penetration depth
    < 5 mm; ``penetration_volume_cm3``: true intersection volume of the sealed hand and the object.
    """

    displacement_cm: float | None
    stable: bool
    six_direction_success: bool | None
    penetration_depth_mm: float | None
    penetration_volume_cm3: float | None
    in_contact: bool | None
    displacement_1s_cm: float | None = None
    distinction: bool | None = None
    errors: dict[str, str] = Field(default_factory=dict)


class GraspMesh(BaseModel):
    """One grasp's posed hand vertices (``params.return_mesh``): the caller's frame in metres, the
    frame and units of the grasp's ``hand`` and ``joints``. Faces and parts: ``GET /v1/hand``."""

    vertices: str = Field(..., description="base64 of little-endian float32 (V, 3), row-major")
    shape: list[int] = Field(..., min_length=2, max_length=2, description="[V, 3]")
    dtype: Literal["float32"] = "float32"
    units: Literal["m"] = "m"

    def decode(self) -> list[tuple[float, float, float]]:
        """The (V, 3) vertices as V tuples, metres."""
        return encoding.rows(encoding.decode(self.vertices, self.dtype, self.shape), 3)  # type: ignore[return-value]


class HandModel(BaseModel):
    """``GET /v1/hand``: the served hand's mesh topology, once (the same for every grasp).

    The faces index the vertices of ``Grasp.mesh``; ``parts[v]`` is the hand part of vertex ``v``
    (``part_names[parts[v]]``, the paper's 16 parts); ``joint_names`` name the rows of
    ``Grasp.joints``.
    """

    model: str = Field(..., description="the hand model's name, as in HandParams.model")
    num_vertices: int
    num_faces: int
    faces: str = Field(..., description="base64 of little-endian int32 (F, 3), row-major")
    faces_shape: list[int] = Field(..., min_length=2, max_length=2, description="[F, 3]")
    faces_dtype: Literal["int32"] = "int32"
    parts: str = Field(..., description="base64 of uint8 (V,): the part id of each vertex")
    parts_dtype: Literal["uint8"] = "uint8"
    part_names: list[str] = Field(..., description="(16,) name of each part id, palm first")
    joint_names: list[str] = Field(..., description="(21,) the rows of Grasp.joints")
    tip_vertex_ids: list[int] = Field(..., description="(5,) fingertip vertices, thumb..pinky")
    num_betas: int
    units: Literal["m"] = "m"

    def decode_faces(self) -> list[tuple[int, int, int]]:
        return encoding.rows(encoding.decode(self.faces, self.faces_dtype, self.faces_shape), 3)  # type: ignore[return-value]

    def decode_parts(self) -> list[int]:
        return list(encoding.decode(self.parts, self.parts_dtype, [self.num_vertices]))


HandSource = HandModel | Callable[[], HandModel]

HAND_COLOUR = (224, 172, 140)
OBJECT_COLOUR = (150, 160, 175)


class Grasp(BaseModel):
    hand: HandParams
    joints: list[list[float]] = Field(..., description="(21, 3) joints then tips, metres")
    keypoints: Keypoints | None = None
    energies: dict[str, float] = Field(default_factory=dict, description="final loss terms")
    maps: ContactMaps | None = None
    stability: StabilityScores | None = None
    mesh: GraspMesh | None = Field(None, description="posed hand vertices (params.return_mesh)")
    timings: dict[str, float] = Field(default_factory=dict, description="seconds")
    # set by GenerateResponse (the object's scale) and by the SDK (where to get GET /v1/hand)
    _hand_source: HandSource | None = PrivateAttr(default=None)
    _object_scale: float = PrivateAttr(default=1.0)

    def use_hand(self, hand: HandSource) -> None:
        """Where ``hand_mesh`` gets the faces: a ``HandModel`` or a function returning one."""
        self._hand_source = hand

    def hand_mesh(
        self, hand: HandModel | None = None
    ) -> tuple[list[tuple[float, float, float]], list[tuple[int, int, int]]]:
        """(vertices (V, 3) metres in the caller's frame, faces (F, 3)) of the posed hand.

        Needs the grasp asked with ``return_mesh=True`` and the hand's faces: ``hand`` (e.g.
        ``Client.hand()``), else the source set by ``use_hand`` (the SDK's clients set it to their
        cached ``GET /v1/hand``)."""
        if self.mesh is None:
            raise ValueError("this grasp has no mesh: ask for it with return_mesh=True")
        model = self._hand(hand)
        verts = self.mesh.decode()
        if len(verts) != model.num_vertices or model.model != self.hand.model:
            raise ValueError(
                f"the hand {model.model!r} ({model.num_vertices} vertices) is not this grasp's "
                f"{self.hand.model!r} ({len(verts)} vertices)"
            )
        return verts, model.decode_faces()

    def _hand(self, hand: HandModel | None) -> HandModel:
        src = hand if hand is not None else self._hand_source
        if src is None:
            raise ValueError(
                "no hand faces: pass hand=Client.hand() (GET /v1/hand) or call use_hand first"
            )
        return src if isinstance(src, HandModel) else src()

    def save_ply(
        self,
        path: str | os.PathLike[str],
        object: Any = None,
        *,
        hand: HandModel | None = None,
        object_format: str | None = None,
        object_scale: float | None = None,
    ) -> Path:
        """Write the posed hand (and ``object``, when given) as one binary PLY, in metres in the
        caller's frame, so the hand sits where it grasps the object.

        Args:
            path: the ``.ply`` to write.
            object: the mesh that was posted: a path (STL, OBJ, OFF, PLY), bytes with
                ``object_format``, a ``(vertices, faces)`` pair or a ``trimesh.Trimesh``, in the
                file's own units.
            hand: the hand's faces (see ``hand_mesh``).
            object_scale: file units -> metres; default the answer's ``object.scale_applied``
                (0.001 for a millimetre mesh).
        Returns the path. Hand vertices come first (skin colour), then the object's (grey).
        """
        verts, faces = self.hand_mesh(hand)
        parts: list[Any] = [(verts, faces, HAND_COLOUR)]
        if object is not None:
            ov, of = meshfiles.read_mesh(object, object_format)
            s = self._object_scale if object_scale is None else float(object_scale)
            parts.append(([(x * s, y * s, z * s) for x, y, z in ov], of, OBJECT_COLOUR))
        return meshfiles.write_ply(path, parts)


LENGTHS_RULE = (
    "every length is in metres, in the mesh file's frame (its axes and origin): a millimetre "
    "file's coordinates are divided by 1000 (object.scale_applied)"
)


class GenerateResponse(BaseModel):
    units: Literal["m"] = Field(default="m", description=LENGTHS_RULE)
    method: str
    gravity: list[float] = Field(..., description="(3,) unit gravity in the caller's frame")
    object: ObjectInfo
    grasps: list[Grasp]
    hand_model: str | None = Field(None, description="the hand model of every grasp")
    timings: dict[str, float] = Field(default_factory=dict, description="seconds")

    def model_post_init(self, __context: Any) -> None:
        for g in self.grasps:
            g._object_scale = float(self.object.scale_applied)

    def use_hand(self, hand: HandSource) -> None:
        """``Grasp.use_hand`` on every grasp."""
        for g in self.grasps:
            g.use_hand(hand)


class StabilityResponse(BaseModel):
    object: ObjectInfo
    results: list[StabilityScores]
    timings: dict[str, float] = Field(default_factory=dict)


class ContactLabel(BaseModel):
    """One simulated hand-object contact (caller's frame, metres, newtons)."""

    point: list[float]
    frame: list[list[float]] = Field(..., description="(3, 3) rows: normal, tangent 1, tangent 2")
    normal_force: float
    friction: list[float] = Field(..., description="(2,) tangential forces, newtons")
    part: int


class HandLabel(BaseModel):
    stable: bool
    displacement_cm: float | None
    contacts: list[ContactLabel]
    params: dict[str, Any] = Field(default_factory=dict, description="what the search chose")
    error: ErrorResponse | None = None


class LabelResult(BaseModel):
    object: ObjectInfo
    labels: list[HandLabel]


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def finished(self) -> bool:
        return self in (JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled)


JobKind = Literal["labels", "grasps", "dataset-unit"]  # dataset-unit: `forcegrasp dataset --queue`


class Job(BaseModel):
    id: str
    kind: JobKind
    status: JobStatus
    progress: float = Field(0.0, ge=0.0, le=1.0)
    error: ErrorResponse | None = None
    result: dict[str, Any] | None = Field(
        None, description="LabelResult (labels) or GenerateResponse (grasps) when succeeded"
    )
    attempts: int = 0
    created_at: float = Field(..., description="unix seconds")
    started_at: float | None = None
    finished_at: float | None = None


class JobAccepted(BaseModel):
    job_id: str
    status: JobStatus = JobStatus.queued
    url: str


class JobList(BaseModel):
    jobs: list[Job]


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    version: str


class Readiness(BaseModel):
    ready: bool
    methods: dict[str, str] = Field(..., description="method -> 'loaded' or why it is unavailable")
    queue: str
    checks: dict[str, bool]
    hand: str | None = Field(None, description="the served hand model (GET /v1/hand)")
    default_method: str = Field(
        DEFAULT_METHOD, description="the method a POST /v1/grasps gets when it names none"
    )
