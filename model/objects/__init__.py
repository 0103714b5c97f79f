"""Object ingestion: meshes in, :class:`GraspObject` in the canonical frame out.

``load_object(source, gravity=(0, 0, -1), units="auto")`` reads OBJ, STL, PLY, OFF, GLB and glTF,
repairs the mesh, puts it in the canonical frame (metres, centre of mass at the origin, gravity
along -z) and samples its surface. Bad input raises a :class:`MeshError` subclass with a stable
``code``. ``GraspObject.sdf`` (see ``.sdf``) and ``GraspObject.convex_parts`` (see ``.decompose``)
are built lazily and cached; ``.primitives`` makes procedural training shapes.
"""

from forcegrasp.model.objects.errors import (
    ALL_ERRORS,
    CorruptMeshError,
    EmptyMeshError,
    FaceIndexError,
    InvalidGravityError,
    MeshError,
    NonFiniteMeshError,
    TooManyFacesError,
    TruncatedMeshError,
    UngraspableSizeError,
    UnknownFormatError,
    ZeroAreaError,
    ZeroVolumeError,
)
from forcegrasp.model.objects.load import load_object
from forcegrasp.model.objects.mass import MassProperties
from forcegrasp.model.objects.types import GraspObject
from forcegrasp.model.objects.ycb import (
    BENCHMARK_OBJECTS,
    BLIND_OBJECTS,
    TRAINING_OBJECTS,
    ycb_mesh_path,
)

__all__ = [
    "ALL_ERRORS",
    "BENCHMARK_OBJECTS",
    "BLIND_OBJECTS",
    "TRAINING_OBJECTS",
    "CorruptMeshError",
    "EmptyMeshError",
    "FaceIndexError",
    "GraspObject",
    "InvalidGravityError",
    "MassProperties",
    "MeshError",
    "NonFiniteMeshError",
    "TooManyFacesError",
    "TruncatedMeshError",
    "UngraspableSizeError",
    "UnknownFormatError",
    "ZeroAreaError",
    "ZeroVolumeError",
    "load_object",
    "ycb_mesh_path",
]
