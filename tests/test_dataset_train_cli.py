"""``forcegrasp dataset`` and ``forcegrasp train`` end to end (one small object, one grasp)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.cli import main
from forcegrasp.model.data.reader import load_training_samples
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.losses import generator_loss
from forcegrasp.model.generator.train import load_checkpoint, stack_samples


def _reconstruction_loss(model: ForceAwareGenerator, bins, samples) -> float:
    """The loss without the KL term on a fixed batch, with fixed latents (seeded draws)."""
    b = stack_samples(samples, bins)
    torch.manual_seed(123)
    with torch.no_grad():
        out = model(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"])
        loss, _ = generator_loss(
            out, bins, b["points"], b["normals"], b["contact"], b["part"], b["force"],
            b["weight"], 0.0,
        )  # fmt: skip
    return float(loss)


@pytest.mark.slow
def test_dataset_then_train(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    args = ["dataset", "--out", str(data), "--objects", "shape:3", "--rotations", "1"]
    assert main([*args, "--grasps", "1"]) == 0
    shards = sorted(data.glob("*.npz"))
    assert [s.name for s in shards] == ["shard-00000.npz"]
    (sample,) = load_training_samples(shards, verify=True)
    assert sample.points.shape == (2048, 3) and sample.force.shape == (2048,)
    assert sample.force.min() >= 0 and sample.displacement_m >= 0
    # the labels are physical: contacts carry force only where the map says contact
    assert np.all(sample.contact[sample.force > 0] > 0.11)
    # a second run finds the shard and builds nothing
    assert main(args) == 0
    assert '"units_already_there": 1' in capsys.readouterr().out

    ckpt = tmp_path / "gen.pt"
    train = ["train", str(data), "--out", str(ckpt), "--epochs", "5", "--batch-size", "1"]
    assert main([*train, "--seed", "0"]) == 0
    model, bins = load_checkpoint(ckpt)
    assert bins.n_bins == 16
    # five steps on the one sample lower its loss below that of the same network untrained
    # (6.71 -> 6.48, 3.3 %, when measured; train_generator seeds torch, then builds the network:
    # the same initial weights here)
    torch.manual_seed(0)
    untrained = ForceAwareGenerator(model.config)
    before = _reconstruction_loss(untrained, bins, [sample])
    after = _reconstruction_loss(model, bins, [sample])
    assert after < 0.98 * before, (before, after)

    # the cpu recipe, stopped after one epoch and resumed to two: one CSV row per epoch
    cpu = ["train", str(data), "--out", str(tmp_path / "cpu.pt"), "--config", "cpu"]
    assert main([*cpu, "--epochs", "1", "--batch-size", "1", "--n-points", "512"]) == 0
    assert main([*cpu, "--epochs", "2", "--batch-size", "1", "--n-points", "512", "--resume"]) == 0
    rows = (tmp_path / "cpu.csv").read_text().splitlines()
    assert rows[0].startswith("epoch,loss") and [r.split(",")[0] for r in rows[1:]] == ["1", "2"]
    assert load_checkpoint(tmp_path / "cpu.pt")[0].config.hidden == 64
