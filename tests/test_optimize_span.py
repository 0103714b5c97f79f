"""The whole-cross-section rule of the candidates (``candidates.cross_span``, ``span_rule``).

A cracker-box-like slab (16 x 6 x 21 cm) is only wrappable across its 6 cm thickness: the patch
measure of ``local_size`` sees a 10 cm patch of a big face as narrow, the whole cross-section does not.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from forcegrasp.model.optimize import SynthConfig
from forcegrasp.model.optimize.candidates import (
    _surface_point,
    cross_span,
    local_size,
    make_candidates,
)


@pytest.fixture(scope="module")
def slab_points() -> np.ndarray:
    box = trimesh.creation.box(extents=(0.16, 0.06, 0.21))
    return np.asarray(trimesh.sample.sample_surface(box, 4000, seed=0)[0])


def test_cross_span_finds_the_thin_side_across_each_approach(slab_points):
    p = slab_points
    # Palm on the narrow 6 x 21 face: close across the 6 cm thickness, knuckles along the height.
    c, w, b, length, mid = cross_span(
        p, np.array([1.0, 0.0, 0.0]), np.array([-0.08, 0.0, 0.0]), 0.03
    )
    assert abs(c[1]) > 0.99 and w == pytest.approx(0.06, abs=0.005)
    assert abs(b[2]) > 0.99 and length == pytest.approx(0.21, abs=0.01)
    assert abs(mid) < 0.005  # the contact was already in the middle of the width
    # Palm on a big face: nothing narrower than the 16 cm width to close across...
    d = np.array([0.0, 1.0, 0.0])
    _, w_big, _, _, _ = cross_span(p, d, np.array([0.0, -0.03, 0.0]), 0.03)
    assert w_big == pytest.approx(0.16, abs=0.01)
    # ... where a 5 cm patch looks wrappable.
    assert local_size(p, d, np.array([0.0, -0.03, 0.0]), 0.05)[1] < 0.085


def test_span_rule_puts_every_candidate_across_a_wrappable_width(slab_points):
    from scipy.spatial.transform import Rotation

    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects import load_object
    from forcegrasp.model.optimize.preshapes import hand_frame

    torch.set_num_threads(1)
    layer = HandLayer.default()
    obj = load_object(trimesh.creation.box(extents=(0.16, 0.06, 0.21)), gravity=(0.0, 0.0, -1.0))
    n_h = hand_frame(layer).palm_normal.double().numpy()
    pts = np.asarray(obj.points, dtype=np.float64)

    def widths(cfg: SynthConfig) -> np.ndarray:
        cands = make_candidates(
            obj, layer, 24, np.array([0.0, 0.0, 1.0]), cfg, np.random.default_rng(3)
        )
        rots = Rotation.from_rotvec(np.stack([c.global_orient.double().numpy() for c in cands]))
        out = []
        for d in rots.apply(n_h):  # the palm normal is the approach
            surf = _surface_point(pts, d, np.zeros(3))  # the approach line through the CoM
            out.append(cross_span(pts, d, surf, 0.03)[1])
        return np.asarray(out)

    span = widths(SynthConfig(span_rule=True))
    patch = widths(SynthConfig())
    assert (span <= 0.095).mean() >= 0.9
    assert (patch <= 0.095).mean() < (span <= 0.095).mean()


def test_strict_opposition_refuses_two_faces_of_an_edge():
    from forcegrasp.model.optimize.assess import pads_oppose
    from forcegrasp.model.optimize.grip import FINGER_PADS, THUMB_PAD

    dmin = np.full(16, 0.02)
    normals = np.zeros((16, 3))
    dmin[THUMB_PAD], dmin[FINGER_PADS[0]] = -0.001, -0.002
    normals[THUMB_PAD] = [0.0, 0.05, 1.0]  # the top face
    normals[FINGER_PADS[0]] = [1.0, -0.05, 0.0]  # a side face: an edge between them
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    assert pads_oppose(dmin, normals, 0.005)  # more than 90 degrees apart
    assert not pads_oppose(dmin, normals, 0.005, max_cos=-0.7)
    normals[FINGER_PADS[0]] = [0.1, 0.0, -1.0]  # the opposite face
    normals[FINGER_PADS[0]] /= np.linalg.norm(normals[FINGER_PADS[0]])
    assert pads_oppose(dmin, normals, 0.005, max_cos=-0.7)
    dmin[THUMB_PAD] = 0.003  # near, not touching: no push in a static-hand simulator
    assert pads_oppose(dmin, normals, 0.005, max_cos=-0.7)
    assert not pads_oppose(dmin, normals, 0.0, max_cos=-0.7)
