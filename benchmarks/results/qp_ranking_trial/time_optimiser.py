"""Seconds of the keypoint-guided optimiser for 16 grasps, and for the same 16 with 3 candidates
each (48), one thread, on the first training YCB object of ``tune_synth``'s full set, with the
shipped generator's least-energy draws of 8. Run from the repository root:
``PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/results/qp_ranking_trial/time_optimiser.py``.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch

sys.path.insert(0, "benchmarks")
torch.set_num_threads(1)

from tune_synth import objects  # noqa: E402

from forcegrasp.model.force_aware import (  # noqa: E402
    checkpoint_path,
    force_keypoints,
    least_energy_of_draws,
    optimise_on_maps,
    sample_maps,
    select_draws,
)
from forcegrasp.model.generator.train import load_checkpoint  # noqa: E402
from forcegrasp.model.gravity import gravity_from_direction  # noqa: E402
from forcegrasp.model.hand import HandLayer  # noqa: E402
from forcegrasp.model.objects import load_object  # noqa: E402

name, src = next(x for x in objects("full") if not x[0].startswith("proc"))
obj = load_object(src, name=name)
obj.sdf(torch.zeros(1, 3))  # the SDF is built once, outside the timing
model, bins = load_checkpoint(checkpoint_path())
g = gravity_from_direction(np.array([0.0, 0.0, -1.0]))
layer = HandLayer.default()
pool = sample_maps(model, bins, obj, 16 * 8, g, 0)
rows, kps = least_energy_of_draws(pool, 16, 8, obj, force_keypoints(g))
maps = select_draws(pool, [int(r) for r in rows if r is not None])
out: dict[str, object] = {"object": name}
for rep in (1, 3):
    m = select_draws(maps, [i for i in range(16) for _ in range(rep)])
    k = [kp for kp in kps for _ in range(rep)]
    t0 = time.perf_counter()
    optimise_on_maps(obj, m, k, seed=0, layer=layer)
    out[f"optimiser_s_batch{16 * rep}"] = time.perf_counter() - t0
print(json.dumps(out))
