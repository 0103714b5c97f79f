"""The viewer page: one self-contained HTML file (three.js, the viewer script and, for a static
page, the data inlined; nothing is fetched from elsewhere).

``build_page(None)`` is the service's ``/viewer`` (the user uploads a mesh; the script calls the
API). ``build_page(data)`` is the static page of ``forcegrasp view``: ``data`` is
``{"hand": GET /v1/hand answer, "response": POST /v1/grasps answer with return_mesh, "object":
object_payload(...)}``, the same wire formats the service page gets, so one script draws both.
"""

from __future__ import annotations

import functools
import html
import json
import re
from importlib import resources
from typing import Any

import numpy as np

from forcegrasp import encoding

THREE_VERSION = "0.187.0"
# Object meshes are drawn with at most this many triangles (vertex clustering beyond it).
MAX_VIEW_FACES = 150_000
_PLACEHOLDER = re.compile(r"\{\{([A-Z_]+)\}\}")


@functools.cache
def _asset(name: str) -> str:
    return (resources.files("forcegrasp.service.viewer") / "static" / name).read_text("utf-8")


def _script_text(text: str, what: str) -> str:
    if "</script" in text.lower():
        raise ValueError(f"{what} contains '</script' and cannot be inlined")
    return text


def object_payload(
    vertices: Any, faces: Any, name: str, max_faces: int = MAX_VIEW_FACES
) -> dict[str, Any]:
    """The object mesh as the viewer reads it (``POST /viewer/object`` answers the same).

    Args:
        vertices: (M, 3) metres, in the mesh file's axes and origin (the frame of the grasps).
        faces: (G, 3) int.
        name: a label.
    Returns:
        ``{"name", "vertices": base64 little-endian float32 (M', 3), "shape", "faces": base64
        int32 (G', 3), "faces_shape", "units": "m", "faces_total": G}``; above ``max_faces``
        triangles the mesh is simplified for drawing (``faces_total`` keeps the true count).
    """
    from forcegrasp.model.render.scene import decimate

    f_total = int(len(faces))
    v, f = decimate(np.asarray(vertices), np.asarray(faces), max_faces)
    v32 = np.ascontiguousarray(v, dtype="<f4")
    f32 = np.ascontiguousarray(f, dtype="<i4")
    return {
        "name": name,
        "vertices": encoding.encode(v32.tobytes(), "float32"),
        "shape": list(v32.shape),
        "faces": encoding.encode(f32.tobytes(), "int32"),
        "faces_shape": list(f32.shape),
        "units": "m",
        "faces_total": f_total,
    }


def build_page(data: dict[str, Any] | None = None, title: str = "forcegrasp viewer") -> str:
    """The viewer's HTML: the service's upload page (``data`` None) or a static page of ``data``."""
    if data is not None:
        missing = {"hand", "response", "object"} - set(data)
        if missing:
            raise ValueError(f"viewer data lacks {sorted(missing)}")
        data_text = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    else:
        data_text = ""
    values = {
        "TITLE": html.escape(title),
        "CSS": _script_text(_asset("viewer.css"), "viewer.css"),
        "DATA": data_text,
        "THREE_VERSION": THREE_VERSION,
        "THREE_CORE": _script_text(_asset("three/three.core.js"), "three.core.js"),
        "THREE_MODULE": _script_text(_asset("three/three.module.js"), "three.module.js"),
        "THREE_ORBIT": _script_text(_asset("three/OrbitControls.js"), "OrbitControls.js"),
        "VIEWER_JS": _script_text(_asset("viewer.js"), "viewer.js"),
    }
    # one pass: text put in is never scanned for placeholders again
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], _asset("viewer.html"))
