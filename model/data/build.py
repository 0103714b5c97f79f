"""Building generator training data: synthesize grasps, force-label them in MuJoCo, keep the maps.

The paper labels GRAB's captured grasps. This project has no captured human grasps it may ship, so
the grasps come from the physics-only synthesizer (``forcegrasp.model.optimize.synthesize``) on the
training objects of ``shared/objects.md`` (procedural shapes and the listed YCB training objects;
the 10 HO3D benchmark objects are refused). Each grasp is then labelled exactly as the paper labels a
dataset grasp (``forcegrasp.model.labelling.label_grasp``: dynamic parameter search, least-acceleration
frame, point contacts) and spread onto the object samples (``contact_maps``). The sample keeps its
final labelling displacement, so training weights it by min(1, 5 cm / d) like the paper.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from forcegrasp.model.data.samples import LabelledSample
from forcegrasp.model.objects import (
    BENCHMARK_OBJECTS,
    TRAINING_OBJECTS,
    GraspObject,
    load_object,
    ycb_mesh_path,
)
from forcegrasp.model.objects.primitives import random_training_shape


@dataclass(frozen=True)
class BuildConfig:
    grasps_per_object: int = 4
    gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)  # direction, canonical frame
    g_mps2: float = 9.81
    seed: int = 0


def training_object(name: str, seed: int = 0) -> GraspObject:
    """A training object by name: ``"shape:<k>"`` for procedural shape k, or a YCB training name."""
    if name.startswith("shape:"):
        k = int(name.split(":", 1)[1])
        return load_object(random_training_shape(seed * 100_003 + k), name=name, seed=seed)
    if name in BENCHMARK_OBJECTS:
        raise ValueError(f"{name} is a benchmark object: it never enters training (objects.md)")
    if name not in TRAINING_OBJECTS:
        raise ValueError(f"{name} is not a training object of objects.md")
    return load_object(ycb_mesh_path(name), name=name, seed=seed)


def default_object_names(n_shapes: int = 32, ycb: bool = True) -> list[str]:
    return [f"shape:{k}" for k in range(n_shapes)] + (list(TRAINING_OBJECTS) if ycb else [])


def build_object_samples(
    obj: GraspObject, config: BuildConfig | None = None, layer: object | None = None
) -> list[LabelledSample]:
    """Synthesize ``grasps_per_object`` grasps of ``obj``, label each, return their samples."""
    from forcegrasp.model.contact import contact_maps
    from forcegrasp.model.labelling import label_grasp
    from forcegrasp.model.optimize.synthesize import synthesize

    cfg = config or BuildConfig()
    g = np.asarray(cfg.gravity, dtype=np.float64)
    g = g / np.linalg.norm(g)
    res = synthesize(obj, cfg.grasps_per_object, g, cfg.seed, layer=layer, progress=False)
    out = []
    for i in range(len(res)):
        hand = res.hand.mesh(i)
        label = label_grasp(hand, obj, gravity_mps2=tuple(cfg.g_mps2 * g), seed=cfg.seed)
        maps = contact_maps(hand, obj, contacts=label)
        assert maps.force is not None
        out.append(
            LabelledSample(
                points=obj.points.astype(np.float32),
                normals=obj.normals.astype(np.float32),
                contact=maps.contact.astype(np.float32),
                part=maps.part,
                force=maps.force.astype(np.float32),
                displacement_m=float(label.displacement_m),
                object=obj.name,
            )
        )
    return out


def iter_samples(
    names: Sequence[str], config: BuildConfig | None = None
) -> Iterator[tuple[str, list[LabelledSample]]]:
    """Samples object by object (``(name, samples)``), so a caller can save and report progress."""
    cfg = config or BuildConfig()
    for name in names:
        yield name, build_object_samples(training_object(name, cfg.seed), cfg)
