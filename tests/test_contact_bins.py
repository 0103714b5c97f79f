"""Force bins: the paper's split points, one-hot encoding, soft-argmax decoding, fitting, saving."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from forcegrasp.model.force_bins import ForceBins


def test_split_points_follow_the_paper() -> None:
    b = ForceBins()  # the authors' GRAB values
    e = b.edges
    assert e.shape == (17,)
    assert e[0] == 0.0 and math.isinf(e[-1])
    # l_i = exp(mu + (6 (i - 2) / (s - 2) - 3) sigma), i = 2..16 (1-based) -> e[1..15]
    for i in range(2, 17):
        expected = math.exp(-1.808 + (6 * (i - 2) / 14 - 3) * 1.4386)
        assert e[i - 1] == pytest.approx(expected, rel=1e-12)
    assert e[1] == pytest.approx(math.exp(-1.808 - 3 * 1.4386))
    assert e[15] == pytest.approx(math.exp(-1.808 + 3 * 1.4386))
    np.testing.assert_allclose(np.diff(np.log(e[1:16])), b.log_width, rtol=1e-12)


def test_encoding_is_one_hot_with_half_open_bins() -> None:
    b = ForceBins()
    e = b.edges
    f = np.array([0.0, e[1] * 0.5, e[1], e[5], np.nextafter(e[5], 0), e[15], 1e6])
    oh = b.encode(f)
    assert oh.shape == (7, 16)
    np.testing.assert_array_equal(oh.sum(-1), 1.0)
    np.testing.assert_array_equal(oh.argmax(-1), [0, 0, 1, 5, 4, 15, 15])
    t = b.encode(torch.as_tensor(f))
    assert isinstance(t, torch.Tensor)
    np.testing.assert_array_equal(t.numpy(), oh)


def test_decoding_one_hot_gives_the_representative() -> None:
    b = ForceBins()
    rep = b.representatives
    e = b.edges
    np.testing.assert_allclose(rep[1:15], 0.5 * (e[1:15] + e[2:16]))
    assert rep[0] == 0.0  # "no force" decodes to no force
    assert rep[-1] == pytest.approx(0.5 * e[15] * (1 + math.exp(b.log_width)))
    back = b.decode(np.eye(16))
    np.testing.assert_allclose(back, rep, rtol=1e-12, atol=1e-15)
    assert b.decode(b.encode(np.array([0.0])))[0] < 1e-15
    mid = ForceBins(zero_bin_midpoint=True)
    assert mid.representatives[0] == pytest.approx(0.5 * e[1])


def test_soft_decoding_of_scores_and_gradient() -> None:
    b = ForceBins()
    rep = b.representatives
    v = np.zeros(16)
    v[[4, 5]] = 1.0  # two equally likely bins -> their average
    assert b.decode(v) == pytest.approx(0.5 * (rep[4] + rep[5]))
    scores = torch.zeros(2, 16, dtype=torch.float64, requires_grad=True)
    with torch.no_grad():
        scores[0, 7] = 1.0
        scores[1, 2] = 0.5
    out = b.decode(scores)
    assert out.shape == (2,)
    out.sum().backward()
    assert scores.grad is not None and torch.isfinite(scores.grad).all()
    assert float(scores.grad[0, 10]) > 0  # more weight on a heavier bin raises the force
    with pytest.raises(ValueError, match="last dimension"):
        b.decode(np.zeros(15))


def test_roundtrip_error_bounds() -> None:
    b = ForceBins()
    rng = np.random.default_rng(0)
    f = np.exp(rng.normal(b.mu, b.sigma, 200_000))
    err = b.roundtrip_error(f)
    w = b.log_width
    # Arithmetic mid-points: at most (e^w - 1)/2 above, (1 - e^-w)/2 below the true force.
    assert err["rel_max"] <= (math.exp(w) - 1) / 2 + 1e-9
    assert err["rel_min"] >= -(1 - math.exp(-w)) / 2 - 1e-9
    assert err["rel_max"] > 0.9 * (math.exp(w) - 1) / 2  # the bound is attained
    assert 0.13 < err["rel_median_abs"] < 0.17  # measured: 0.152
    assert err["share_inside"] == pytest.approx(0.9973, abs=0.001)  # +-3 sigma of a normal


def test_fit_recovers_the_log_normal() -> None:
    rng = np.random.default_rng(1)
    f = np.exp(rng.normal(0.3, 0.8, 50_000))
    f[rng.random(f.size) < 0.7] = 0.0  # most points carry no force: ignored
    b = ForceBins.fit([f[:20_000], f[20_000:]])
    assert b.mu == pytest.approx(0.3, abs=0.02)
    assert b.sigma == pytest.approx(0.8, abs=0.02)
    # With contact maps: only points with contact > 0.22 count (the protocol).
    contact = np.where(np.arange(f.size) % 2 == 0, 0.9, 0.1)
    f2 = f.copy()
    f2[contact < 0.22] *= 100.0  # far-away points with odd forces do not move the fit
    b2 = ForceBins.fit(torch.as_tensor(f2), torch.as_tensor(contact))
    assert b2.mu == pytest.approx(0.3, abs=0.03)
    with pytest.raises(ValueError, match="two positive"):
        ForceBins.fit(np.zeros(10))
    with pytest.raises(ValueError, match="must match"):
        ForceBins.fit(f, contact[:10])


def test_bins_save_and_load() -> None:
    b = ForceBins(mu=0.1, sigma=0.7, n_bins=12, temperature=0.05)
    d = json.loads(json.dumps(b.to_dict()))
    assert ForceBins.from_dict(d) == b
    with pytest.raises(ValueError):
        ForceBins(sigma=0.0)
