"""The generator network, its losses and training (small configurations, synthetic maps)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR

from forcegrasp.model.data.samples import LabelledSample, load_samples, save_samples
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.pointnet2 import ball_query, farthest_point_sample
from forcegrasp.model.generator.train import (
    TrainConfig,
    load_checkpoint,
    save_checkpoint,
    train_generator,
)


def _sphere_sample(seed: int, n: int = 256) -> LabelledSample:
    """A 5 cm sphere held from below: contact on the lower cap, part by azimuth, forces there."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    normals = v / np.linalg.norm(v, axis=1, keepdims=True)
    points = 0.05 * normals
    contact = np.clip((-normals[:, 2] - 0.5) * 2.0, 0.0, 1.0)
    part = (
        np.floor((np.arctan2(normals[:, 1], normals[:, 0]) + np.pi) / (2 * np.pi) * 4) % 4 * 3 + 3
    )
    force = np.where(contact > 0.5, 0.2 + 0.1 * contact, 0.0)
    return LabelledSample(
        points.astype(np.float32), normals.astype(np.float32), contact.astype(np.float32),
        part.astype(np.int64), force.astype(np.float32), displacement_m=0.01 * (1 + seed),
    )  # fmt: skip


def test_fps_and_ball_query_shapes_and_properties() -> None:
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(2, 100, 3, generator=g)
    idx = farthest_point_sample(xyz, 10)
    assert idx.shape == (2, 10)
    assert all(len(set(row.tolist())) == 10 for row in idx)  # distinct points
    centres = xyz[torch.arange(2)[:, None], idx]
    nb = ball_query(xyz, centres, 0.3, 8)
    d = (xyz[torch.arange(2)[:, None, None], nb] - centres[:, :, None]).norm(dim=-1)
    assert nb.shape == (2, 10, 8) and bool((d <= 0.3 + 1e-6).all())


def test_forward_and_sample_shapes_and_ranges() -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR)
    s = _sphere_sample(0)
    p = torch.as_tensor(s.points)[None].repeat(2, 1, 1)
    n = torch.as_tensor(s.normals)[None].repeat(2, 1, 1)
    bins = ForceBins()
    out = model(p, n, torch.as_tensor(s.contact)[None].repeat(2, 1),
                torch.as_tensor(s.part)[None].repeat(2, 1),
                bins.encode(torch.as_tensor(s.force))[None].repeat(2, 1, 1))  # fmt: skip
    assert out.contact.shape == (2, 256) and out.part_logits.shape == (2, 256, 16)
    assert out.force_logits.shape == (2, 256, 16) and out.kl.shape == (2,)
    assert bool((out.kl >= 0).all())
    samp = model.sample(p, n, generator=torch.Generator().manual_seed(1))
    assert float(samp.contact.min()) >= 0.0 and float(samp.contact.max()) <= 1.0
    assert int(samp.part.max()) < 16


def test_training_reduces_loss_and_checkpoint_round_trip(tmp_path) -> None:
    samples = [_sphere_sample(i) for i in range(4)]
    res = train_generator(samples, TrainConfig(epochs=30, batch_size=4, lr=3e-3), TINY_GENERATOR)
    first, last = res.history[0], res.history[-1]
    assert last["part"] < 0.7 * first["part"], (first, last)
    assert last["contact"] < first["contact"] and last["loss"] < first["loss"], (first, last)
    assert last["force"] < first["force"], (first, last)  # the force branch learns too
    path = tmp_path / "gen.pt"
    save_checkpoint(path, res.model, res.bins)
    model2, bins2 = load_checkpoint(path)
    assert bins2 == res.bins
    p = torch.as_tensor(samples[0].points)[None]
    n = torch.as_tensor(samples[0].normals)[None]
    a = res.model.eval().sample(p, n, generator=torch.Generator().manual_seed(3))
    b = model2.sample(p, n, generator=torch.Generator().manual_seed(3))
    assert torch.allclose(a.contact, b.contact) and torch.allclose(a.force_logits, b.force_logits)


def test_cross_entropy_force_loss_learns_the_bins() -> None:
    from forcegrasp.model.generator.losses import LossWeights

    samples = [_sphere_sample(i) for i in range(4)]

    def force_ratio(kind: str) -> float:
        cfg = TrainConfig(epochs=30, batch_size=4, lr=3e-3, weights=LossWeights(force_loss=kind))
        hist = train_generator(samples, cfg, TINY_GENERATOR).history
        return hist[-1]["force"] / hist[0]["force"]

    ce, l1 = force_ratio("ce"), force_ratio("l1")
    assert ce < 0.9 and ce < l1, (ce, l1)  # measured here: ce 0.82, l1 0.98 after 30 steps


def test_unknown_force_loss_is_refused() -> None:
    from forcegrasp.model.generator.losses import LossWeights

    with pytest.raises(ValueError, match="force_loss"):
        train_generator(
            [_sphere_sample(0)],
            TrainConfig(epochs=1, weights=LossWeights(force_loss="l2")),
            TINY_GENERATOR,
        )


def test_training_is_deterministic_for_a_seed() -> None:
    samples = [_sphere_sample(i) for i in range(2)]
    cfg = TrainConfig(epochs=2, batch_size=2, seed=7)
    h1 = train_generator(samples, cfg, TINY_GENERATOR).history
    h2 = train_generator(samples, cfg, TINY_GENERATOR).history
    assert h1 == h2


def test_sample_shard_round_trip_and_weight(tmp_path) -> None:
    samples = [_sphere_sample(i) for i in range(3)]
    save_samples(tmp_path / "s.npz", samples)
    back = load_samples(tmp_path / "s.npz")
    assert len(back) == 3
    np.testing.assert_allclose(back[1].force, samples[1].force)
    assert back[2].part.dtype == np.int64
    assert samples[0].weight == 1.0  # 1 cm < 5 cm
    assert LabelledSample(*[x for x in (samples[0].points, samples[0].normals, samples[0].contact,
                          samples[0].part, samples[0].force)], displacement_m=0.1).weight == pytest.approx(0.5)  # fmt: skip
