"""``forcegrasp generate MESH --n 8 --gravity 0,0,-1 --seed 0 --out DIR``: grasps for a mesh.

``--mano MANO_RIGHT.pkl`` (default ``$FORCEGRASP_MANO_PATH``) makes the grasps on a user's MANO hand
instead of the embedded open hand; ``grasps.json`` names the hand model.

Writes ``DIR/grasps.json`` (the same JSON as ``POST /v1/grasps`` answers) and ``DIR/grasp_000.ply``
... (each posed hand). One units rule for both (``UNITS_RULE``, also in ``--help`` and in the JSON's
``units``): every length is in metres in the mesh file's frame. A PLY overlays a metre mesh as it
is; over a millimetre mesh, scale it by 1000 (``object.scale_applied`` in the JSON is 0.001).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from forcegrasp.api import DEFAULT_METHOD
from forcegrasp.commands.arguments import (
    add_gravity_argument,
    add_mano_argument,
    deprecated_alias,
    missing_inputs,
)

UNITS_RULE = (
    "Units: grasps.json and the PLY files give every length in metres, in the mesh file's frame "
    "(its axes and origin); for a millimetre mesh the coordinates are divided by 1000, so scale a "
    'PLY by 1000 to overlay the mesh. grasps.json says so in "units": "m" and '
    '"object.scale_applied".'
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = UNITS_RULE
    parser.add_argument("mesh", type=Path, help="OBJ, STL, PLY, OFF, GLB or glTF file")
    parser.add_argument("--n", type=int, default=8, help="number of grasps (1..64, default 8)")
    add_gravity_argument(parser)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--method", default=DEFAULT_METHOD, help=f"generation method (default {DEFAULT_METHOD})"
    )
    parser.add_argument("--units", choices=("auto", "m", "mm"), default="auto")
    parser.add_argument("--score", action="store_true", help="run the stability scores")
    parser.add_argument(
        "--return-maps", action="store_true", help="include the per-point maps (REST return_maps)"
    )
    deprecated_alias(parser, "--maps", "--return-maps", nargs=0)
    add_mano_argument(parser, "a MANO file to grasp with instead of the open hand")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder: grasps.json and grasp_000.ply ... (metres, see Units below)",
    )
    parser.add_argument("--render", type=Path, default=None, metavar="PNG",
                        help="also draw a contact sheet of the grasps to PNG")  # fmt: skip
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads (default: the server's policy, FORCEGRASP_TORCH_THREADS or 1)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _threads(requested: int | None) -> int:
    """The server's thread policy (``Settings.torch_threads``: ``FORCEGRASP_TORCH_THREADS``, 1 by
    default), unless ``--threads`` says otherwise. Torch's own default (one thread per core) is
    several times slower for these small batched problems on a shared machine."""
    if requested is not None:
        return max(1, requested)
    from forcegrasp.service.settings import Settings

    try:
        return max(1, int(Settings.from_env().torch_threads))
    except Exception:  # another FORCEGRASP_* variable is invalid: the server would refuse it too
        return 1


@contextmanager
def progress_bar(label: str, off: bool = False) -> Iterator[Callable[[float], None] | None]:
    """A percentage bar on stderr for the pipeline's ``progress`` callback (None when ``off``)."""
    if off:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=100, desc=label, unit="%", file=sys.stderr, dynamic_ncols=True)

    def progress(f: float) -> None:
        done = int(round(100 * min(1.0, max(0.0, f))))
        if done > bar.n:
            bar.update(done - bar.n)

    try:
        yield progress
    finally:
        bar.close()


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from forcegrasp import api

    try:
        params = api.GenerateParams(
            n=args.n,
            gravity=list(args.gravity),
            seed=args.seed,
            method=args.method,
            units=args.units,
            return_maps=args.return_maps,
            score=args.score,
        )
    except ValidationError as e:
        err = e.errors()[0]
        print(
            f"forcegrasp generate: {'.'.join(map(str, err['loc']))}: {err['msg']}", file=sys.stderr
        )
        return 2
    if missing_inputs("forcegrasp generate", args.mesh):
        return 2

    import numpy as np
    import torch
    import trimesh

    from forcegrasp.model import pipeline
    from forcegrasp.service import operations
    from forcegrasp.service.errors import ApiError

    torch.set_num_threads(_threads(args.threads))
    try:
        hand_name = pipeline.use_hand(args.mano)
    except (OSError, ValueError) as e:
        print(f"forcegrasp generate: --mano: {e}", file=sys.stderr)
        return 2
    fmt = args.mesh.suffix.lstrip(".").lower()
    try:
        obj = operations.load_mesh(
            args.mesh.read_bytes(),
            fmt,
            params.gravity,
            params.units,
            max_faces=500_000,
            name=args.mesh.name,
        )
        print(
            f"{args.mesh.name}: {obj.units_detected} (scale {obj.scale_to_metres:g}), "
            f"{len(obj.mesh.faces)} faces; {params.n} grasps by {params.method} on the "
            f"{hand_name} hand...",
            file=sys.stderr,
        )
        with progress_bar(params.method, off=args.no_progress) as progress:
            res = operations.run_generation(obj, params, progress)
    except ApiError as e:
        print(f"forcegrasp generate: {e.code}: {e.message}", file=sys.stderr)
        return 1
    except (pipeline.UnknownMethod, pipeline.MethodUnavailable) as e:
        names = ", ".join(pipeline.method_names())
        print(
            f"forcegrasp generate: method {params.method!r}: {e} (known: {names})", file=sys.stderr
        )
        return 1
    except pipeline.GenerationFailed as e:
        print(f"forcegrasp generate: method {params.method!r} made no grasp: {e}", file=sys.stderr)
        return 1
    body = operations.generate_response(obj, res)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "grasps.json").write_text(json.dumps(body.model_dump(mode="json"), indent=1))
    assert res.canonical is not None
    hand = res.canonical.hand
    faces = hand.faces.cpu().numpy()
    for i in range(hand.batch_size):
        # UNITS_RULE: metres in the file's frame, like grasps.json.
        verts = obj.to_caller(hand.vertices[i].detach().cpu().double().numpy())
        verts_m = np.asarray(verts) * obj.scale_to_metres
        mesh = trimesh.Trimesh(verts_m, faces, process=False)
        mesh.export(args.out / f"grasp_{i:03d}.ply")
    line = f"wrote {args.out / 'grasps.json'} and {hand.batch_size} PLY files (metres"
    line += ", the mesh was mm: scale by 1000 to overlay)" if obj.scale_to_metres != 1.0 else ")"
    if params.score:
        stable = sum(1 for g in body.grasps if g.stability and g.stability.stable)
        line += f"; {stable}/{len(body.grasps)} stable (< 2 cm)"
    print(line + f" in {res.timings['total_s']:.1f} s", file=sys.stderr)
    if args.render is not None:
        from forcegrasp.model.render.draw import contact_sheet
        from forcegrasp.model.render.load import scenes_from_generation

        doc = body.model_dump(mode="json")
        scenes = scenes_from_generation(obj, res, doc, pipeline.hand_layer())
        title = f"{params.method}: {len(scenes)} grasps of {args.mesh.name}"
        print(f"wrote {contact_sheet(scenes, args.render, title=title)}", file=sys.stderr)
    return 0
