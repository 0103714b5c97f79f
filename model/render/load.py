"""Scenes from files: the ``grasps.json`` that ``forcegrasp generate`` writes (the ``POST
/v1/grasps`` answer) and the mesh it was made for, posed with the hand layer (torch).

Frames: the file's hands, keypoints and maps are in the mesh file's frame in metres; the object is
loaded with ``load_object`` and brought back to that frame (``obj.to_input``), so everything lines
up in metres.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from forcegrasp.model.render.scene import (
    GraspScene,
    contacts_by_proximity,
    contacts_from_maps,
    nearest_face_normals,
)


def read_document(path: str | Path) -> dict[str, Any]:
    """The grasps file as a dict with a ``grasps`` list (a bare list is wrapped)."""
    from forcegrasp.model.evaluate.grasp_files import GraspFileError

    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise GraspFileError(f"{path}: not JSON: {e}") from e
    if isinstance(doc, list):
        doc = {"grasps": doc}
    if not isinstance(doc, dict) or not isinstance(doc.get("grasps"), list):
        raise GraspFileError(f'{path}: expected {{"grasps": [...]}}')
    return doc


def units_of(doc: dict[str, Any], units: str | None) -> str:
    if units and units != "auto":
        return units
    scale = (doc.get("object") or {}).get("scale_applied")
    if scale is None:
        return "auto"
    return "m" if abs(float(scale) - 1.0) < 1e-9 else "mm"


def object_in_file_frame(obj: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (M, 3) metres in the mesh file's axes and origin, faces (G, 3))`` of a loaded
    ``GraspObject``."""
    t = np.asarray(obj.to_input, dtype=np.float64)
    v = np.asarray(obj.mesh.vertices, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]
    return v, np.asarray(obj.mesh.faces, dtype=np.int64)


def pose_hands(
    hands: list[dict[str, Any]], layer: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(vertices (B, V, 3) metres, faces (F, 3), parts (V,))`` of MANO-format hands (dicts of
    lists) on ``layer``, in the frame their parameters are in."""
    import torch

    from forcegrasp.model.evaluate.grasp_files import GraspFileError

    for i, h in enumerate(hands):
        if h.get("model", layer.name) != layer.name:
            raise GraspFileError(
                f"grasp {i} is for hand model {h['model']!r}, but the hand layer is {layer.name!r}"
            )

    def stack(k: str) -> torch.Tensor:
        return torch.as_tensor(np.array([h[k] for h in hands], dtype=np.float32))

    with torch.no_grad():
        out = layer(
            global_orient=stack("global_orient"),
            hand_pose=stack("hand_pose"),
            betas=stack("betas"),
            transl=stack("transl"),
        )
    return (
        out.vertices.detach().cpu().double().numpy(),
        out.faces.cpu().numpy().astype(np.int64),
        out.parts.cpu().numpy().astype(np.int64),
    )


def caption_for(doc: dict[str, Any], i: int, object_name: str) -> str:
    """``"mug.stl #0 · 1.2 cm"``: object, grasp index and displacement when scored."""
    g = doc["grasps"][i] if i < len(doc["grasps"]) else {}
    text = f"{object_name} #{i}"
    st = g.get("stability") if isinstance(g, dict) else None
    if isinstance(st, dict) and st.get("displacement_cm") is not None:
        text += f" \u00b7 {float(st['displacement_cm']):.1f} cm"
    return text


def scenes_from_document(
    doc: dict[str, Any],
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    hands: list[dict[str, Any]],
    gravity: np.ndarray,
    layer: Any,
    object_name: str = "object",
) -> list[GraspScene]:
    """One :class:`GraspScene` per grasp of ``doc`` (validated ``hands`` from ``read_grasps``)."""
    hv, hf, parts = pose_hands(hands, layer)
    scenes = []
    for i in range(len(hands)):
        g = doc["grasps"][i] if isinstance(doc["grasps"][i], dict) else {}
        s = GraspScene(
            hand_vertices=hv[i],
            hand_faces=hf,
            object_vertices=object_vertices,
            object_faces=object_faces,
            gravity=np.asarray(gravity, dtype=np.float64),
            hand_parts=parts,
            caption=caption_for(doc, i, object_name),
        )
        maps = g.get("maps")
        if isinstance(maps, dict) and maps.get("points"):
            s.contact_points, s.contact_forces = contacts_from_maps(
                maps["points"], maps["contact"], maps["force"]
            )
        else:
            s.contact_points = contacts_by_proximity(hv[i], object_vertices, object_faces)
        kp = g.get("keypoints")
        if isinstance(kp, dict) and kp.get("points"):
            s.keypoint_points = np.asarray(kp["points"], dtype=np.float64).reshape(-1, 3)
            s.keypoint_forces = np.asarray(kp.get("forces") or [0.0] * len(s.keypoint_points))
            s.keypoint_normals = nearest_face_normals(
                object_vertices, object_faces, s.keypoint_points
            )
        st = g.get("stability")
        if isinstance(st, dict):
            s.scores = {k: v for k, v in st.items() if isinstance(v, int | float | bool)}
        scenes.append(s)
    return scenes


def load_scenes(
    grasps_path: str | Path,
    mesh_path: str | Path,
    units: str | None = None,
    layer: Any = None,
) -> list[GraspScene]:
    """Scenes of every grasp in ``grasps_path`` on the mesh ``mesh_path``.

    ``units`` (``"m"``/``"mm"``): the mesh file's units; default: what the grasps file says it was
    read as (``object.scale_applied``), else auto-detected.
    """
    from forcegrasp.model.evaluate.grasp_files import read_grasps
    from forcegrasp.model.objects import load_object

    doc = read_document(grasps_path)
    hands, gravity = read_grasps(grasps_path)
    g = np.array([0.0, 0.0, -1.0]) if gravity is None else gravity / np.linalg.norm(gravity)
    obj = load_object(Path(mesh_path), gravity=g, units=units_of(doc, units))
    if layer is None:
        from forcegrasp.model.hand import HandLayer

        layer = HandLayer.default()
    ov, of = object_in_file_frame(obj)
    return scenes_from_document(doc, ov, of, hands, g, layer, object_name=Path(mesh_path).name)


def scenes_from_generation(obj: Any, res: Any, doc: dict[str, Any], layer: Any) -> list[GraspScene]:
    """Scenes of a fresh ``pipeline.generate`` result ``res`` on ``obj`` (what ``generate
    --render`` draws), ``doc`` being its wire answer as JSON. The method's force maps are drawn even
    when the answer leaves them out (``return_maps`` false)."""
    canon = getattr(res, "canonical", None)
    if canon is not None and canon.contact is not None and canon.force is not None:
        t = np.asarray(obj.to_input, dtype=np.float64)
        points = (np.asarray(obj.points, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]).tolist()
        doc = {**doc, "grasps": [dict(g) for g in doc["grasps"]]}
        for i, g in enumerate(doc["grasps"]):
            if not g.get("maps"):
                g["maps"] = {
                    "points": points,
                    "contact": np.asarray(canon.contact[i]).tolist(),
                    "force": np.asarray(canon.force[i]).tolist(),
                }
    ov, of = object_in_file_frame(obj)
    hands = [g["hand"] for g in doc["grasps"]]
    g = np.asarray(doc.get("gravity") or obj.gravity_input, dtype=np.float64)
    return scenes_from_document(doc, ov, of, hands, g / np.linalg.norm(g), layer, str(obj.name))
