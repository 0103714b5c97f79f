"""Turn ``forcegrasp generate``'s ``grasps.json`` (or a saved ``POST /v1/grasps`` answer) into the
JSON Lines input of ``forcegrasp label`` (format: ``forcegrasp.model.labelling.batch``):

    .venv/bin/python examples/grasps_to_jsonl.py out/grasps.json --object examples/065-a_cups.stl \\
        --out out/grasps.jsonl

One line per grasp: its id, the mesh path (relative to the output file, as ``forcegrasp label``
reads it), the MANO-format hand in the mesh file's frame (``hand_frame: caller``) and the gravity
the grasps were made for. Standard library only.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("grasps", type=Path, help="grasps.json of forcegrasp generate")
    p.add_argument("--object", type=Path, required=True, help="the mesh the grasps were made on")
    p.add_argument("--out", type=Path, required=True, help="JSON Lines file to write")
    args = p.parse_args()
    body = json.loads(args.grasps.read_text())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    mesh = os.path.relpath(args.object.resolve(), args.out.resolve().parent)
    stem = args.object.stem
    with args.out.open("w") as f:
        for i, g in enumerate(body["grasps"]):
            rec = {
                "id": f"{stem}-{i:03d}",
                "object": mesh,
                "hand": g["hand"],
                "hand_frame": "caller",
                "gravity": body["gravity"],
            }
            f.write(json.dumps(rec) + "\n")
    print(f"wrote {len(body['grasps'])} grasps to {args.out}")


if __name__ == "__main__":
    main()
