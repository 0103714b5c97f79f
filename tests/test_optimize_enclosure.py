"""The enclosure of a static hand's penetration, its escape-cover pull, and the squeeze balance.

Crafted "hands": sets of points placed against a 6 cm cube (the object's canonical frame), inside
it on chosen faces, so the answers are known: points in all six faces cage the cube, points in one
face let it escape the other way, and no penetration reads -1.
"""

from __future__ import annotations

import pytest
import torch
import trimesh

from forcegrasp.model.optimize import grip as G

HALF = 0.03


@pytest.fixture(scope="module")
def cube():
    from forcegrasp.model.objects import load_object

    torch.set_num_threads(1)
    return load_object(trimesh.creation.box(extents=(2 * HALF,) * 3), gravity=(0.0, 0.0, -1.0))


def _face_points(axis: int, sign: float, depth_m: float, k: int = 5) -> torch.Tensor:
    """(k*k, 3) points ``depth_m`` inside face ``sign * axis`` (outside when negative), spread
    over the middle of the face."""
    u = torch.linspace(-0.4 * HALF, 0.4 * HALF, k)
    a, b = torch.meshgrid(u, u, indexing="ij")
    p = torch.zeros(k * k, 3)
    others = [i for i in range(3) if i != axis]
    p[:, others[0]] = a.reshape(-1)
    p[:, others[1]] = b.reshape(-1)
    p[:, axis] = sign * (HALF - depth_m)
    return p


def _hand(faces: list[tuple[int, float]], depth_m: float = 0.002) -> torch.Tensor:
    return torch.cat([_face_points(a, s, depth_m) for a, s in faces])[None]


def test_sphere_directions_are_unit_and_spread() -> None:
    d = G.sphere_directions(256)
    assert d.shape == (256, 3)
    assert torch.allclose(d.norm(dim=1), torch.ones(256), atol=1e-5)
    assert float(d.mean(0).norm()) < 0.01
    # every direction of the sphere is within 15 degrees of a sample
    probe = torch.nn.functional.normalize(
        torch.randn(500, 3, generator=torch.Generator().manual_seed(0)), dim=1
    )
    assert float((probe @ d.T).max(1).values.min()) > 0.96


def test_enclosure_of_a_caged_cube_one_face_and_none(cube) -> None:
    six = [(a, s) for a in range(3) for s in (-1.0, 1.0)]
    hands = [_hand(six), _hand([(2, -1.0)]), _hand([(0, -1.0), (0, 1.0)])]
    out = []
    for v in hands:
        out.append(float(G.enclosure(cube, v, cube.sdf(v))[0]))
    caged, tray, pinch = out
    assert caged > 0.5  # every escape direction is met by a face within ~55 degrees
    assert tray < -0.9  # the cube leaves upwards: nothing pushes back
    assert -0.1 < pinch < 0.1  # squeezed along x, free along y and z (friction's job)
    outside = _hand(six, depth_m=-0.002)
    assert float(G.enclosure(cube, outside, cube.sdf(outside))[0]) == -1.0


def test_gravity_enclosure_of_a_tray(cube) -> None:
    tray = _hand([(2, -1.0)])
    sdf = cube.sdf(tray)
    down = torch.tensor([0.0, 0.0, -1.0])
    assert float(G.enclosure(cube, tray, sdf, down)[0]) > 0.4  # the palm under it carries it
    assert float(G.enclosure(cube, tray, sdf, -down)[0]) < -0.4  # upside down it falls


def test_escape_cover_pulls_the_points_that_close_an_escape(cube) -> None:
    below = _face_points(2, -1.0, 0.002)
    above = _face_points(2, 1.0, -0.004)  # 4 mm above the top face: near, not touching
    v = torch.cat([below, above])[None].requires_grad_(True)
    term = G.escape_cover_term(cube, v, cube.sdf(v))
    assert float(term.detach()) > 0.0
    term.sum().backward()
    g = v.grad[0]
    # the pull moves a point above the cube down into it; the points below get no pull
    assert float(g[len(below) :, 2].max()) > 0.0
    assert float(g[: len(below)].abs().max()) == 0.0
    caged = _hand([(a, s) for a in range(3) for s in (-1.0, 1.0)]).requires_grad_(True)
    assert float(G.escape_cover_term(cube, caged, cube.sdf(caged)).detach()) == 0.0


def test_squeeze_balance_of_opposed_and_one_sided_squeezes(cube) -> None:
    down = torch.tensor([0.0, 0.0, -1.0])
    pinch = _hand([(0, -1.0), (0, 1.0)])
    one = _hand([(0, 1.0)])
    b_pinch = float(G.squeeze_balance(cube, pinch, cube.sdf(pinch), down, weight_depth_m=0.0)[0])
    b_one = float(G.squeeze_balance(cube, one, cube.sdf(one), down, weight_depth_m=0.0)[0])
    assert b_pinch < 0.05
    assert b_one > 0.9


def test_synthesize_ranks_by_enclosure_when_asked(cube) -> None:
    from forcegrasp.model.optimize import synthesize
    from forcegrasp.model.optimize.config import enclosure_config

    cfg = enclosure_config().with_(steps=30, candidates_per_grasp=1, rank_enclosure=1e6)
    res = synthesize(cube, 4, seed=0, config=cfg, progress=False)
    enc = [g.energies["enclosure"] for g in res]
    assert all(-1.0 <= e <= 1.0 for e in enc)
    assert all(-1.0 <= g.energies["gravity_enclosure"] <= 1.0 for g in res)
    short = [max(0.0, cfg.enclosure_margin - e) for e in enc]
    assert short == sorted(short)  # the enclosure dominates the score, best first
    assert "balance" in res[0].energies
