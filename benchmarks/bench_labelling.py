"""Benchmark of the MuJoCo force labelling: time per sample, stable share, search vs fixed parameter.

Scenes: the crafted box-hand scenes of ``forcegrasp.model.labelling.crafted`` (known answers) and,
when the shipped hand loads, real-hand scenes: training primitives resting on the upturned open
hand, and the hand closed round them (see ``real_hand_scenes``).

For every scene it runs ``label_grasp`` with the default search (the authors' protocol: 20 coarse +
25 fine candidates of 1000 steps), with the search plus the 5 cm early stop, and with a single
fixed damping ratio (1.0), on one core (``torch`` and MuJoCo single-threaded), and prints a table
and a summary: median seconds per sample, share of stable samples, displacement search vs fixed.

Run: ``python benchmarks/bench_labelling.py [--no-real] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcegrasp.model.labelling import ForceLabel, SearchConfig, crafted, label_grasp


def real_hand_scenes(quick: bool = False) -> list[tuple[str, Any, Any, tuple]]:
    """(name, HandMesh, GraspObject, gravity) of the shipped hand round training objects (procedural
    shapes and training YCB objects, see shared/objects.md); [] when the hand cannot be loaded."""
    try:
        import trimesh

        from forcegrasp.model.hand import HandLayer
        from forcegrasp.model.labelling.hand_scenes import standard_scenes
        from forcegrasp.model.objects import load_object
        from forcegrasp.model.objects.ycb import ycb_mesh_path

        layer = HandLayer.default()
    except Exception as exc:  # the hand model or the objects are not there
        print(f"(real-hand scenes skipped: {type(exc).__name__}: {exc})")
        return []
    objects = {
        "box5": load_object(trimesh.creation.box(extents=(0.05, 0.05, 0.05))),
        "sphere3": load_object(trimesh.creation.icosphere(3, radius=0.03)),
        "cylinder": load_object(trimesh.creation.cylinder(radius=0.025, height=0.12)),
    }
    if not quick:
        for n in ("014_lemon", "056_tennis_ball", "065-a_cups", "009_gelatin_box"):
            objects[n] = load_object(ycb_mesh_path(n))
    return [(s.name, s.hand, s.obj, s.gravity_mps2) for s in standard_scenes(layer, objects)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-real", action="store_true", help="crafted scenes only")
    ap.add_argument("--repeat", type=int, default=1, help="timing repeats per scene (median)")
    ap.add_argument("--quick", action="store_true", help="procedural objects only")
    args = ap.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass

    g0 = (0.0, 0.0, -9.81)
    scenes: list[tuple[str, Any, Any, tuple]] = [
        ("crafted/" + s.name, s.hand, s.obj, g0) for s in crafted.all_scenes()
    ]
    if not args.no_real:
        scenes += real_hand_scenes(args.quick)

    configs = {
        "search": SearchConfig(),
        "search+stop": SearchConfig(early_stop_m=0.05),
        "fixed": SearchConfig(mode="fixed", fixed_dampratio=1.0),
    }
    rows: list[Row] = []
    print(
        f"{'scene':34s} {'t_search':>8s} {'cpu':>6s} {'t_stop':>6s} {'d_search':>9s} "
        f"{'d_fixed':>8s} {'stable s/f':>10s} {'ratio':>7s} {'contacts':>8s} {'sumN N':>8s}"
    )
    print(f"{'':34s} {'s':>8s} {'s':>6s} {'s':>6s} {'cm':>9s} {'cm':>8s}")
    for name, hand, obj, gravity in scenes:
        res = {}
        for key, cfg in configs.items():
            times, cpu = [], []
            for _ in range(max(1, args.repeat)):
                t0, c0 = time.perf_counter(), time.process_time()
                lab = label_grasp(hand, obj, gravity_mps2=gravity, search=cfg)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            res[key] = (lab, statistics.median(times), statistics.median(cpu))
        row = Row(
            name=name,
            search=res["search"][0],
            stop=res["search+stop"][0],
            fixed=res["fixed"][0],
            t_search=res["search"][1],
            cpu_search=res["search"][2],
            t_stop=res["search+stop"][1],
        )
        rows.append(row)
        ls, lf = row.search, row.fixed
        print(
            f"{name:34s} {row.t_search:8.3f} {row.cpu_search:6.2f} {row.t_stop:6.2f} "
            f"{100 * ls.displacement_m:9.3f} {100 * lf.displacement_m:8.3f} "
            f"{str(ls.stable)[0]}/{str(lf.stable)[0]:>8s} {ls.params['dampratio']:7.3f} "
            f"{len(ls.contacts):8d} {ls.total_normal_force:8.2f}"
            + ("" if row.same_with_stop else "   (early stop changed the outcome)")
        )
    summarise(rows)


@dataclass
class Row:
    name: str
    search: ForceLabel
    stop: ForceLabel
    fixed: ForceLabel
    t_search: float
    cpu_search: float
    t_stop: float

    @property
    def same_with_stop(self) -> bool:
        return self.stop.stable == self.search.stable and bool(
            np.isclose(self.stop.displacement_m, self.search.displacement_m, atol=1e-4)
        )


def summarise(rows: list[Row]) -> None:
    def med(xs: list[float]) -> float:
        return statistics.median(xs) if xs else float("nan")

    print()
    for title, sel in (
        ("all scenes", rows),
        ("real-hand scenes", [r for r in rows if not r.name.startswith("crafted/")]),
        ("crafted scenes", [r for r in rows if r.name.startswith("crafted/")]),
    ):
        n = len(sel)
        if not n:
            continue
        d_s = np.array([r.search.displacement_m for r in sel])
        d_f = np.array([r.fixed.displacement_m for r in sel])
        st_s = sum(r.search.stable for r in sel)
        st_f = sum(r.fixed.stable for r in sel)
        print(f"== {title}: {n}")
        print(
            f"  s/sample, default search (45 x 1000 steps): median {med([r.t_search for r in sel]):.3f} "
            f"wall, {med([r.cpu_search for r in sel]):.3f} CPU; max {max(r.t_search for r in sel):.3f} wall"
        )
        print(
            f"  s/sample, search + 5 cm early stop: median {med([r.t_stop for r in sel]):.3f} wall"
        )
        print(
            f"  early stop changed the outcome on {sum(not r.same_with_stop for r in sel)} of {n}"
        )
        print(
            f"  stable (< 5 cm): search {st_s}/{n} = {st_s / n:.2f}; fixed ratio 1.0 {st_f}/{n} = {st_f / n:.2f}"
        )
        both = (d_s < 0.05) & (d_f < 0.05)
        if both.any():
            print(
                f"  displacement where both stable ({both.sum()}): search mean {100 * d_s[both].mean():.3f} cm, "
                f"median {100 * np.median(d_s[both]):.3f} cm; fixed mean {100 * d_f[both].mean():.3f} cm, "
                f"median {100 * np.median(d_f[both]):.3f} cm"
            )
        print(
            f"  search displacement <= fixed on {(d_s <= d_f + 1e-9).sum()} of {n}; median displacement "
            f"search {100 * np.median(d_s):.3f} cm vs fixed {100 * np.median(d_f):.3f} cm"
        )


if __name__ == "__main__":
    main()
