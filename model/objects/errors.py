"""Errors raised for meshes forcegrasp cannot use.

Every error is a :class:`MeshError`, itself a ``ValueError``, with a stable machine-readable ``code``
(the service returns it to clients) and a ``detail`` dict of the numbers behind the message.
``http_status`` is the status the REST service should answer with: 400 when the upload could not
be read as a mesh at all, 422 when it was read but is not a graspable object.
"""

from __future__ import annotations

from typing import Any


class MeshError(ValueError):
    """A mesh that cannot be turned into a :class:`GraspObject`."""

    code: str = "mesh_error"
    http_status: int = 422

    def __init__(self, message: str, **detail: Any) -> None:
        super().__init__(message)
        self.message = message
        self.detail: dict[str, Any] = detail

    def as_dict(self) -> dict[str, Any]:
        """``{"code", "message", "detail"}``, JSON-ready."""
        return {"code": self.code, "message": self.message, "detail": dict(self.detail)}


class UnknownFormatError(MeshError):
    """The file type is not one of OBJ, STL, PLY, OFF, GLB, glTF (or could not be recognised)."""

    code = "unknown_format"
    http_status = 400


class CorruptMeshError(MeshError):
    """The file claims a known format but cannot be parsed (truncated, inconsistent header, ...)."""

    code = "corrupt_mesh"
    http_status = 400


class TruncatedMeshError(CorruptMeshError):
    """The file ends before what its own header (or its last record) says it holds."""

    code = "truncated_mesh"


class FaceIndexError(CorruptMeshError):
    """A face refers to a vertex the file does not have (index 0 in OBJ, past the end, ...)."""

    code = "bad_face_index"


class EmptyMeshError(MeshError):
    """The file parsed but holds no triangles."""

    code = "empty_mesh"


class NonFiniteMeshError(MeshError):
    """Some vertex coordinates are NaN or infinite."""

    code = "non_finite"


class ZeroAreaError(MeshError):
    """All triangles are degenerate: the surface has (numerically) no area."""

    code = "zero_area"


class ZeroVolumeError(MeshError):
    """The mesh is flat (all vertices on a plane or a line): it encloses no volume."""

    code = "zero_volume"


class TooManyFacesError(MeshError):
    """More triangles than the configured limit (checked on the file header before parsing)."""

    code = "too_many_faces"
    http_status = 413


class UngraspableSizeError(MeshError):
    """After unit handling the object is too small or too large for a human hand."""

    code = "ungraspable_size"


class InvalidGravityError(MeshError):
    """The gravity direction is zero or not finite."""

    code = "invalid_gravity"


ALL_ERRORS: tuple[type[MeshError], ...] = (
    UnknownFormatError,
    CorruptMeshError,
    TruncatedMeshError,
    FaceIndexError,
    EmptyMeshError,
    NonFiniteMeshError,
    ZeroAreaError,
    ZeroVolumeError,
    TooManyFacesError,
    UngraspableSizeError,
    InvalidGravityError,
)
