"""Contact sheets of finished runs: the grasps of a ``forcegrasp benchmark`` folder.

``benchmark_contact_sheet(DIR)`` reads ``DIR/grasps.jsonl`` (one row per grasp: the object, its
rotation, the hand in the object's canonical frame, the scores), poses each hand on its object
(gravity -z, as the benchmark ran it) and writes ``DIR/contact_sheet.png``, captioned with the
object and the simulation displacement.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from forcegrasp.model.render.scene import GraspScene, hand_object_scene

SHEET_NAME = "contact_sheet.png"


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a benchmark ``grasps.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def pick_rows(rows: list[dict[str, Any]], max_panels: int) -> list[dict[str, Any]]:
    """Up to ``max_panels`` rows with a hand, spread over the objects: every object's first
    rotation, then each one's second, and so on (file order within an object)."""
    by_object: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("hand_canonical") and not r.get("method_error"):
            by_object.setdefault(str(r["object"]), []).append(r)
    picked: list[dict[str, Any]] = []
    depth = 0
    while len(picked) < max_panels and any(len(v) > depth for v in by_object.values()):
        for v in by_object.values():
            if len(v) > depth and len(picked) < max_panels:
                picked.append(v[depth])
        depth += 1
    return picked


def caption(row: dict[str, Any]) -> str:
    """``"006_mustard_bottle r3 · 1.2 cm"`` (``n/a`` when the simulation failed)."""
    d = row.get("score_displacement_cm")
    text = f"{row['object']} r{row.get('rotation_index', 0)}"
    return text + (f" \u00b7 {float(d):.1f} cm" if d is not None else " \u00b7 n/a")


def benchmark_scenes(
    rows: list[dict[str, Any]],
    load_object: Callable[[str, np.ndarray], Any] | None = None,
    layer: Any = None,
) -> list[GraspScene]:
    """Scenes (canonical frame of each object, gravity -z) of benchmark ``rows``.

    ``load_object(name, rotation)`` gives the ``GraspObject`` a row was made on (default: the
    benchmark's own ``load_benchmark_object``).
    """
    import torch

    if load_object is None:
        from forcegrasp.model.evaluate.benchmark import load_benchmark_object

        load_object = load_benchmark_object
    if layer is None:
        from forcegrasp.model.hand import HandLayer

        layer = HandLayer.default()
    scenes = []
    for r in rows:
        h = r["hand_canonical"]
        if h.get("model", layer.name) != layer.name:
            raise ValueError(
                f"row {r['object']} r{r.get('rotation_index')} is for hand {h['model']!r}; "
                f"the hand layer is {layer.name!r}"
            )
        obj = load_object(str(r["object"]), np.asarray(r["rotation"], dtype=np.float64))

        def t(k: str, h: dict[str, Any] = h) -> torch.Tensor:
            return torch.as_tensor(np.asarray(h[k], dtype=np.float32))[None]

        with torch.no_grad():
            out = layer(
                global_orient=t("global_orient"),
                hand_pose=t("hand_pose"),
                betas=t("betas"),
                transl=t("transl"),
            )
        scenes.append(hand_object_scene(out.mesh(0), obj, caption(r)))
    return scenes


def benchmark_contact_sheet(
    run_dir: str | Path,
    out: str | Path | None = None,
    max_panels: int = 20,
    load_object: Callable[[str, np.ndarray], Any] | None = None,
) -> Path | None:
    """Write the contact sheet of the benchmark run in ``run_dir`` (default ``run_dir /
    contact_sheet.png``); None when no row has a hand to draw."""
    from forcegrasp.model.render.draw import contact_sheet

    run = Path(run_dir)
    rows = read_rows(run / "grasps.jsonl")
    picked = pick_rows(rows, max_panels)
    if not picked:
        return None
    method = None
    report = run / "report.json"
    if report.is_file():
        method = (json.loads(report.read_text()).get("meta") or {}).get("method")
    title = f"{method or 'benchmark'}: {len(picked)} of {len(rows)} grasps (displacement, 35 steps)"
    scenes = benchmark_scenes(picked, load_object=load_object)
    return contact_sheet(scenes, out or run / SHEET_NAME, title=title)
