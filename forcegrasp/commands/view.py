"""``forcegrasp view GRASPS --object MESH --out page.html``: saved grasps as one static web page.

GRASPS is the ``grasps.json`` of ``forcegrasp generate`` (the ``POST /v1/grasps`` answer). The page
holds everything (three.js, the hand, the object, the grasps), works offline in any browser with
WebGL, and is the same viewer the service serves at ``/viewer``: turn the view, switch grasps, see
the force map (``generate --return-maps``), keypoints with their forces, and the scores (``--score``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from forcegrasp.commands.arguments import add_mano_argument, missing_inputs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("grasps", type=Path, help="grasps.json (from forcegrasp generate)")
    parser.add_argument("--object", type=Path, required=True, help="the mesh the grasps are for")
    parser.add_argument("--out", type=Path, required=True, help="HTML file to write")
    parser.add_argument("--units", choices=("auto", "m", "mm"), default=None,
                        help="the mesh's units (default: as the grasps file says)")  # fmt: skip
    add_mano_argument(parser, "the MANO file the grasps were made on")


def run(args: argparse.Namespace) -> int:
    prog = "forcegrasp view"
    if missing_inputs(prog, args.grasps, args.object):
        return 2
    import numpy as np

    from forcegrasp.model import pipeline
    from forcegrasp.model.evaluate.grasp_files import GraspFileError, read_grasps
    from forcegrasp.model.objects import MeshError, load_object
    from forcegrasp.model.render.load import (
        object_in_file_frame,
        pose_hands,
        read_document,
        units_of,
    )
    from forcegrasp.service import operations
    from forcegrasp.service.viewer.page import build_page, object_payload

    t0 = time.perf_counter()
    try:
        pipeline.use_hand(args.mano)
    except (OSError, ValueError) as e:
        print(f"{prog}: --mano: {e}", file=sys.stderr)
        return 2
    try:
        doc = read_document(args.grasps)
        hands, gravity = read_grasps(args.grasps)
        g = np.array([0.0, 0.0, -1.0]) if gravity is None else gravity / np.linalg.norm(gravity)
        obj = load_object(args.object, gravity=g, units=units_of(doc, args.units))
        verts, _, _ = pose_hands(hands, pipeline.hand_layer())
    except (GraspFileError, MeshError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    grasps = []
    for i, entry in enumerate(doc["grasps"]):
        grasp = dict(entry) if isinstance(entry, dict) and "hand" in entry else {"hand": hands[i]}
        grasp["mesh"] = operations.mesh_to_api(verts[i]).model_dump(mode="json")
        grasps.append(grasp)
    response = {
        "method": doc.get("method", "saved grasps"),
        "gravity": g.tolist(),
        **{k: v for k, v in doc.items() if k not in ("grasps", "gravity", "method")},
        "grasps": grasps,
    }
    ov, of = object_in_file_frame(obj)
    data = {
        "hand": operations.hand_model().model_dump(mode="json"),
        "response": response,
        "object": object_payload(ov, of, args.object.name),
    }
    title = f"forcegrasp: {len(grasps)} grasps of {args.object.name}"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(build_page(data, title=title), encoding="utf-8")
    size_mb = args.out.stat().st_size / 1e6
    print(
        f"wrote {args.out} ({size_mb:.1f} MB, offline) in {time.perf_counter() - t0:.1f} s",
        file=sys.stderr,
    )
    return 0
