"""``forcegrasp object MESH``: load a mesh and report what forcegrasp makes of it.

Prints the units detected and the scale applied, extents, vertex/face counts, volume, whether the
repaired mesh is watertight, what the repair changed, the number of convex parts, and the time of
each step. ``--json`` prints the same as one JSON object. Exit status 1 for a mesh that cannot be
used (the error's code is printed), 0 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from forcegrasp.commands.arguments import add_gravity_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mesh", type=Path, help="mesh file: OBJ, STL, PLY, OFF, GLB or glTF")
    add_gravity_argument(parser)
    parser.add_argument(
        "--units",
        choices=("auto", "m", "mm"),
        default="auto",
        help="units of the file; auto takes metres unless the mesh is larger than 2 units (mm)",
    )
    parser.add_argument(
        "--max-faces", type=int, default=500_000, help="largest accepted face count (500000)"
    )
    parser.add_argument(
        "--no-decompose", action="store_true", help="skip the convex decomposition (about 1 s)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def report(args: argparse.Namespace) -> dict[str, Any]:
    """Load ``args.mesh`` and collect the report (raises ``MeshError`` for a bad mesh)."""
    import numpy as np

    from forcegrasp.model.objects import load_object
    from forcegrasp.model.objects.sdf import sdf_grid

    obj = load_object(args.mesh, gravity=args.gravity, units=args.units, max_faces=args.max_faces)
    out = obj.summary()
    out["oriented_extents_m"] = sorted(
        np.asarray(obj.mesh.bounding_box_oriented.primitive.extents).tolist(), reverse=True
    )
    timing = {"load_s": obj.load_seconds}
    grid = sdf_grid(obj)
    timing["sdf_grid_s"] = grid.build_seconds
    out["sdf_grid"] = {"shape_xyz": list(grid.shape_xyz), "cell_m": grid.cell}
    if not args.no_decompose:
        t0 = time.perf_counter()
        parts = obj.convex_parts()
        timing["convex_parts_s"] = time.perf_counter() - t0
        out["convex_parts"] = len(parts)
    out["timing"] = timing
    return out


def _print_text(r: dict[str, Any]) -> None:
    def cm(v: list[float]) -> str:
        return " x ".join(f"{x * 100:.1f}" for x in v) + " cm"

    rep = {k: v for k, v in r["repairs"].items() if v and k not in ("watertight", "components")}
    mass = r.get("mass", {})
    lines = [
        f"object       {r['name']} ({r['file_type']})",
        f"units        {r['units_detected']} (scale to metres {r['scale_to_metres']:g})",
        f"extents      {cm(r['extents_m'])} canonical axes; {cm(r['oriented_extents_m'])} oriented box",
        f"mesh         {r['vertices']} vertices, {r['faces']} faces ({r['faces_input']} in the file)",
        f"volume       {mass.get('volume_m3', float('nan')) * 1e6:.1f} cm^3 "
        f"(centre of mass by {mass.get('method', '?')})",
        f"watertight   {'yes' if r['watertight'] else 'no'}; components {r['repairs']['components']}",
        f"repairs      {', '.join(f'{k} {v}' for k, v in rep.items()) or 'none'}",
        f"gravity      {', '.join(f'{g:.3f}' for g in r['gravity_input'])} (input frame) -> -z",
    ]
    if "convex_parts" in r:
        lines.append(f"convex parts {r['convex_parts']}")
    t = r["timing"]
    lines.append("timing       " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in t.items()))
    print("\n".join(lines))


def run(args: argparse.Namespace) -> int:
    from forcegrasp.model.objects import MeshError

    try:
        r = report(args)
    except MeshError as e:
        if args.json:
            print(json.dumps({"error": e.as_dict()}))
        print(f"forcegrasp object: error [{e.code}]: {e}", file=sys.stderr)
        return 1
    except (FileNotFoundError, IsADirectoryError, PermissionError) as e:
        print(f"forcegrasp object: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(r))
    else:
        _print_text(r)
    return 0
