"""``forcegrasp render GRASPS --object MESH --out PNG``: a picture of saved grasps (headless).

GRASPS is the ``grasps.json`` of ``forcegrasp generate`` (the ``POST /v1/grasps`` answer). One grasp
(``--grasp I``) is drawn from two or three views; ``--sheet`` draws every grasp, one panel each. The
hand and object are flat-shaded; contact points are coloured by their normal force (the file's force
map, from ``generate --return-maps``; without one, the hand-object contacts in grey), keypoints carry
arrows for their forces, and a green arrow shows gravity.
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
    parser.add_argument("--out", type=Path, required=True, help="PNG file to write")
    parser.add_argument("--grasp", type=int, default=0, help="which grasp to draw (default 0)")
    parser.add_argument("--views", type=int, choices=(1, 2, 3), default=3, help="views (3)")
    parser.add_argument(
        "--sheet", action="store_true", help="a contact sheet of every grasp instead"
    )
    parser.add_argument("--units", choices=("auto", "m", "mm"), default=None,
                        help="the mesh's units (default: as the grasps file says)")  # fmt: skip
    add_mano_argument(parser, "the MANO file the grasps were made on")


def run(args: argparse.Namespace) -> int:
    prog = "forcegrasp render"
    if missing_inputs(prog, args.grasps, args.object):
        return 2
    from forcegrasp.model.evaluate.grasp_files import GraspFileError
    from forcegrasp.model.objects import MeshError
    from forcegrasp.model.render.draw import contact_sheet, render_grasp
    from forcegrasp.model.render.load import load_scenes, read_document

    t0 = time.perf_counter()
    layer = None
    if args.mano is not None:
        from forcegrasp.model.hand import HandLayer

        try:
            layer = HandLayer.from_mano(args.mano)
        except (OSError, ValueError) as e:
            print(f"{prog}: --mano: {e}", file=sys.stderr)
            return 2
    try:
        scenes = load_scenes(args.grasps, args.object, units=args.units, layer=layer)
    except (GraspFileError, MeshError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    if args.sheet:
        method = read_document(args.grasps).get("method")
        title = f"{method}: {len(scenes)} grasps of {args.object.name}" if method else None
        out = contact_sheet(scenes, args.out, title=title)
    else:
        if not 0 <= args.grasp < len(scenes):
            print(f"{prog}: --grasp {args.grasp}: the file has {len(scenes)}", file=sys.stderr)
            return 2
        out = render_grasp(scenes[args.grasp], args.out, views=args.views)
    print(f"wrote {out} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
