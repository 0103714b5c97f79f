"""The CPU training recipe's pieces: cached PointNet++ grouping (same result), validation by
object, the per-epoch CSV, periodic checkpoints and a resume that equals an uninterrupted run."""

from __future__ import annotations

import csv
import dataclasses

import torch
from generator_configs import TINY_GENERATOR
from test_generator import _sphere_sample

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.train import CONFIGS, TrainConfig, train_generator


def test_cached_grouping_gives_the_same_forward_pass() -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR)
    s = _sphere_sample(0)
    p = torch.as_tensor(s.points)[None].repeat(2, 1, 1)
    n = torch.as_tensor(s.normals)[None].repeat(2, 1, 1)
    c = torch.as_tensor(s.contact)[None].repeat(2, 1)
    part = torch.as_tensor(s.part)[None].repeat(2, 1)
    f = ForceBins().encode(torch.as_tensor(s.force))[None].repeat(2, 1, 1)
    assert isinstance(f, torch.Tensor)
    gr = model.backbone.grouping(p[:1]).take(torch.tensor([0, 0]))
    torch.manual_seed(1)
    a = model(p, n, c, part, f)
    torch.manual_seed(1)
    b = model(p, n, c, part, f, gr)
    assert torch.equal(a.contact, b.contact) and torch.equal(a.force_logits, b.force_logits)


def test_resumed_training_equals_an_uninterrupted_run(tmp_path) -> None:
    samples = [_sphere_sample(i) for i in range(4)]
    cfg = TrainConfig(epochs=3, batch_size=2, lr=3e-3, seed=5)
    whole = train_generator(samples, cfg, TINY_GENERATOR, save_path=tmp_path / "a.pt")
    part = train_generator(
        samples, dataclasses.replace(cfg, epochs=2), TINY_GENERATOR, save_path=tmp_path / "b.pt"
    )
    assert len(part.history) == 2
    resumed = train_generator(
        samples, cfg, TINY_GENERATOR, save_path=tmp_path / "b.pt", resume=True
    )
    assert [r["loss"] for r in resumed.history] == [r["loss"] for r in whole.history]
    for k, v in whole.model.state_dict().items():
        assert torch.equal(v, resumed.model.state_dict()[k]), k


def test_validation_csv_and_best_checkpoint(tmp_path) -> None:
    train = [_sphere_sample(i) for i in range(4)]
    val = [_sphere_sample(10 + i) for i in range(2)]
    cfg = TrainConfig(epochs=12, batch_size=4, lr=3e-3)
    res = train_generator(
        train, cfg, TINY_GENERATOR, val_samples=val, csv_path=tmp_path / "log.csv",
        save_path=tmp_path / "gen.pt", save_every=4,
    )  # fmt: skip
    rows = list(csv.DictReader(open(tmp_path / "log.csv")))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 13))
    assert {"loss", "val_loss", "val_contact", "seconds"} <= set(rows[0])
    # the loss goes down on the training batch and on the held-out spheres (same task)
    assert float(rows[-1]["loss"]) < float(rows[0]["loss"])
    assert float(rows[-1]["val_loss"]) < float(rows[0]["val_loss"])
    assert (tmp_path / "gen.best.pt").exists() and (tmp_path / "gen.pt").exists()
    assert res.history[-1]["val_loss"] == float(rows[-1]["val_loss"]) or abs(
        res.history[-1]["val_loss"] - float(rows[-1]["val_loss"])
    ) < 1e-5 * abs(res.history[-1]["val_loss"])


def test_cpu_recipe_is_smaller_and_learns_on_a_fixed_batch() -> None:
    cpu_train, cpu_net = CONFIGS["cpu"]
    paper_net = CONFIGS["paper"][1]

    def params(cfg) -> int:  # type: ignore[no-untyped-def]
        return sum(p.numel() for p in ForceAwareGenerator(cfg).parameters())

    def grouped(cfg) -> int:  # type: ignore[no-untyped-def]  # points the SA MLPs run on
        return cfg.pointnet.sa1[0] * cfg.pointnet.sa1[2] + cfg.pointnet.sa2[0] * cfg.pointnet.sa2[2]

    assert params(cpu_net) < params(paper_net) and grouped(cpu_net) < 0.5 * grouped(paper_net)
    assert cpu_train.n_points == 1024 and cpu_train.weights.force_loss == "ce"
    # the recipe's training settings on a small batch (fewer points, the small test network)
    samples = [_sphere_sample(i) for i in range(4)]
    cfg = dataclasses.replace(cpu_train, epochs=25, batch_size=4, n_points=128, lr=3e-3)
    hist = train_generator(samples, cfg, TINY_GENERATOR).history
    # measured: loss 6.61 -> 4.47, contact 0.622 -> 0.558, part 2.75 -> 1.40, force 4.61 -> 2.56
    # (seeded, so the same every run). The recipe's free bits add a constant floor to the loss
    # (48 latent dimensions x 0.25 nats at the full KL weight of 0.05: 0.6, about half of it in
    # the ramped first epoch), so the learning shows in the reconstruction terms. At the paper's
    # stability weight 2 (the recipe before issue 11's check) the contact term did not move
    # (0.622 -> 0.623) and the force term less (-> 4.10): the stability gradient dominated.
    assert hist[-1]["loss"] < hist[0]["loss"] - 0.4, (hist[0], hist[-1])
    assert hist[-1]["contact"] < 0.95 * hist[0]["contact"], (hist[0], hist[-1])
    assert hist[-1]["part"] < 0.7 * hist[0]["part"], (hist[0], hist[-1])
    assert hist[-1]["force"] < 0.8 * hist[0]["force"], (hist[0], hist[-1])
