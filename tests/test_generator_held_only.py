"""Training on the grasps that held in the labelling scene only (``TrainConfig.max_displacement_m``,
``forcegrasp train --max-displacement``)."""

from __future__ import annotations

import dataclasses

import pytest
from generator_configs import TINY_GENERATOR
from test_generator import _sphere_sample

from forcegrasp.model.generator.train import (
    TrainConfig,
    checkpoint_info,
    held_samples,
    mean_contact_force,
    train_generator,
)


def _samples() -> list:
    # _sphere_sample(i) has a labelling displacement of (1 + i) cm; the contact scales with i so
    # that the mean force of a subset tells which samples were used
    out = []
    for i in range(4):
        s = _sphere_sample(i)
        out.append(dataclasses.replace(s, force=s.force * (1.0 + i)))
    return out


def test_held_samples_keeps_those_below_the_limit_in_order() -> None:
    s = _samples()
    assert [x.displacement_m for x in held_samples(s, 0.025)] == pytest.approx([0.01, 0.02])
    assert held_samples(s, 0.01) == []  # strictly below
    assert held_samples(s, None) == s and held_samples(s, None) is not s
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="max_displacement_m"):
            held_samples(s, bad)


def test_training_sees_only_the_held_samples(tmp_path) -> None:
    s = _samples()
    cfg = TrainConfig(epochs=1, batch_size=2, max_displacement_m=0.025)
    val = [dataclasses.replace(_sphere_sample(j), object="val") for j in (0, 3)]  # 1 and 4 cm
    res = train_generator(s, cfg, TINY_GENERATOR, save_path=tmp_path / "g.pt", val_samples=val)
    assert res.mean_contact_force_n == pytest.approx(mean_contact_force(s[:2]))
    assert res.mean_contact_force_n != pytest.approx(mean_contact_force(s))
    info = checkpoint_info(tmp_path / "g.pt")
    assert info.data is not None
    assert (info.data["train_samples"], info.data["val_samples"]) == (2, 1)
    assert info.train_config is not None and info.train_config["max_displacement_m"] == 0.025
    with pytest.raises(ValueError, match="no training sample"):
        train_generator(s, dataclasses.replace(cfg, max_displacement_m=0.005), TINY_GENERATOR)


def test_train_command_takes_the_limit(tmp_path, capsys) -> None:
    from forcegrasp.cli import main
    from forcegrasp.model.data.samples import save_samples

    shard = tmp_path / "spheres.npz"
    save_samples(shard, _samples())
    args = ["train", str(shard), "--config", "cpu", "--epochs", "1", "--n-points", "128"]
    args += ["--val-fraction", "0"]
    assert main([*args, "--out", str(tmp_path / "a.pt"), "--max-displacement", "0.035"]) == 0
    info = checkpoint_info(tmp_path / "a.pt")
    assert info.train_config is not None and info.train_config["max_displacement_m"] == 0.035
    assert info.data is not None and info.data["train_samples"] == 3
    out = capsys.readouterr().out
    assert '"max_displacement_m": 0.035' in out and '"train": 3' in out
    assert main([*args, "--out", str(tmp_path / "b.pt"), "--max-displacement", "0.001"]) == 2
    assert "no training sample" in capsys.readouterr().err
    assert not (tmp_path / "b.pt").exists()
    assert main([*args, "--out", str(tmp_path / "c.pt"), "--max-displacement", "-1"]) == 2
    assert "must be > 0" in capsys.readouterr().out
