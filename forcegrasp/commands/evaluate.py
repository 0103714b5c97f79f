"""``forcegrasp evaluate GRASPS --object MESH``: score saved grasps with the evaluation suite.

GRASPS is the JSON the generator writes (``{"grasps": [{"hand": {model, global_orient, hand_pose,
betas, transl}}, ...]}``, hands in the mesh file's frame, metres). Prints the report (Markdown, or
JSON with ``--json``); ``--out DIR`` also writes ``report.json``, ``report.md`` and ``grasps.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from forcegrasp.commands.arguments import add_gravity_argument

GRASPS_FORMAT = (
    'The grasps file is JSON: {"grasps": [{"hand": {"model": "anny-open-right" (the hand the '
    'grasps were made on), "global_orient": [3 floats, axis-angle radians], "hand_pose": [45 '
    'floats, 15 joints x axis-angle radians], "betas": [10 floats, optional], "transl": [3 '
    'floats, metres]}}, ...], "gravity": [gx, gy, gz] (optional)}. Hands are in the mesh '
    "file's frame, in metres (for a millimetre mesh: its axes and origin, lengths divided by "
    "1000). This is the grasps.json of `forcegrasp generate` and the answer of POST /v1/grasps; "
    "a bare list of grasps, or of hands, is read too."
)

METRIC_CHOICES = ("displacement", "six_direction", "penetration", "volume", "voxel")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = GRASPS_FORMAT
    parser.add_argument(
        "grasps", type=Path, help="grasps file: JSON, as `forcegrasp generate` writes (see below)"
    )
    parser.add_argument("--object", required=True, type=Path, help="the object's mesh file")
    parser.add_argument(
        "--units", choices=("auto", "m", "mm"), default="auto", help="mesh units (default auto)"
    )
    add_gravity_argument(
        parser,
        default=None,
        help="gravity direction in the mesh frame (default: the file's, else 0,0,-1)",
    )
    parser.add_argument(
        "--metrics",
        nargs="+",
        choices=METRIC_CHOICES,
        default=list(METRIC_CHOICES),
        help="metrics to run (default all; depth and contact always run)",
    )
    parser.add_argument("--out", type=Path, default=None, help="folder for report and rows")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from forcegrasp.model.evaluate.grasp_files import (
        GraspFileError,
        hands_to_canonical,
        read_grasps,
    )
    from forcegrasp.model.objects import MeshError, load_object

    prog = "forcegrasp evaluate"
    if not args.grasps.is_file():
        print(f"{prog}: no such grasps file: {args.grasps}", file=sys.stderr)
        return 2
    if not args.object.is_file():
        print(f"{prog}: no such mesh file: {args.object}", file=sys.stderr)
        return 2
    try:
        hands, file_gravity = read_grasps(args.grasps)
    except GraspFileError as e:
        print(f"{prog}: {args.grasps}: {e}", file=sys.stderr)
        return 2
    gravity = args.gravity if args.gravity is not None else file_gravity
    try:
        obj = load_object(
            args.object, gravity=(0.0, 0.0, -1.0) if gravity is None else gravity, units=args.units
        )
    except (MeshError, ValueError) as e:
        print(f"{prog}: {args.object}: {e}", file=sys.stderr)
        return 2

    from forcegrasp.model.evaluate import Report, joints_of, score_grasps
    from forcegrasp.model.hand import HandLayer

    layer = HandLayer.default()
    try:
        batch = hands_to_canonical(obj, hands, layer)
    except (GraspFileError, ValueError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    scores = score_grasps(batch, obj, metrics=args.metrics, progress=not args.no_progress)
    report = Report.from_scores(
        scores,
        joints=joints_of(batch),
        meta={
            "grasps_file": str(args.grasps),
            "object": obj.name,
            "units": obj.units_detected,
            "hand_model": layer.name,
            "metrics": list(args.metrics),
        },
    )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "report.json").write_text(report.to_json() + "\n")
        (args.out / "report.md").write_text(report.to_markdown(f"Evaluation of {args.grasps.name}"))
        with (args.out / "grasps.jsonl").open("w") as f:
            for i, s in enumerate(scores):
                f.write(json.dumps({"index": i, **s.to_dict()}, allow_nan=False) + "\n")
    print(
        report.to_json() if args.json else report.to_markdown(f"Evaluation of {args.grasps.name}")
    )
    return 0
