"""The generator without the force branch (ablation ``no-force``), the training mean contact force
in the checkpoint (ablation ``avg-force``), and the ``cpu-no-force`` recipe from the CLI."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR
from test_generator import _sphere_sample

from forcegrasp.commands.train import CONFIG_NAMES
from forcegrasp.model.data.samples import save_samples
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.losses import generator_loss
from forcegrasp.model.generator.train import (
    CONFIGS,
    TrainConfig,
    checkpoint_info,
    load_checkpoint,
    mean_contact_force,
    save_checkpoint,
    stack_samples,
    train_generator,
)

NO_FORCE = dataclasses.replace(TINY_GENERATOR, force_branch=False)


def _batch(n: int = 2) -> dict[str, torch.Tensor]:
    return stack_samples([_sphere_sample(i) for i in range(n)], ForceBins())


def test_no_force_network_has_no_force_weights_and_no_force_output() -> None:
    torch.manual_seed(0)
    full, ablated = ForceAwareGenerator(TINY_GENERATOR), ForceAwareGenerator(NO_FORCE)
    assert ablated.force_vae is None
    assert not any(k.startswith("force_vae") for k in ablated.state_dict())
    n_full = sum(p.numel() for p in full.parameters())
    n_abl = sum(p.numel() for p in ablated.parameters())
    assert full.force_vae is not None
    assert n_full - n_abl == sum(p.numel() for p in full.force_vae.parameters())
    b = _batch()
    out = ablated(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"])
    assert out.force_logits is None and not out.has_force and out.kl.shape == (2,)
    samp = ablated.sample(b["points"], b["normals"], generator=torch.Generator().manual_seed(0))
    assert samp.force_logits is None and samp.contact.shape == (2, 256)
    assert full.sample(b["points"], b["normals"]).has_force


def test_no_force_loss_has_no_force_or_stability_term() -> None:
    torch.manual_seed(0)
    bins = ForceBins()
    b = _batch()
    args = (b["points"], b["normals"], b["contact"], b["part"], b["force"], b["weight"], 0.01)
    model = ForceAwareGenerator(NO_FORCE)
    with torch.no_grad():
        out = model(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"])
        loss, terms = generator_loss(out, bins, *args)
    assert set(terms) == {"contact", "part", "kl"}
    # the loss is exactly the contact + part + KL terms (nothing else slipped in)
    w = b["weight"]
    cw = 1.0 + 5.0 * b["contact"]
    l_c = (cw * (out.contact - b["contact"]).abs()).mean(-1)
    l_p = torch.nn.functional.cross_entropy(
        out.part_logits.transpose(1, 2), b["part"], reduction="none"
    ).mean(-1)
    expect = (w * (l_c + 0.5 * l_p + 0.01 * out.kl)).mean()
    assert float(loss) == pytest.approx(float(expect), rel=1e-6)
    full = ForceAwareGenerator(TINY_GENERATOR)
    out_f = full(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"])
    assert set(generator_loss(out_f, bins, *args)[1]) == {
        "contact", "part", "force", "stability", "kl"
    }  # fmt: skip


def test_no_force_generator_trains_and_round_trips(tmp_path) -> None:
    samples = [_sphere_sample(i) for i in range(4)]
    res = train_generator(samples, TrainConfig(epochs=15, batch_size=4, lr=3e-3), NO_FORCE)
    first, last = res.history[0], res.history[-1]
    assert "force" not in last and last["part"] < 0.8 * first["part"], (first, last)
    path = tmp_path / "nf.pt"
    save_checkpoint(path, res.model, res.bins, mean_contact_force_n=res.mean_contact_force_n)
    model, _ = load_checkpoint(path)
    assert model.config.force_branch is False and model.force_vae is None
    assert checkpoint_info(path).force_branch is False
    b = _batch()
    a = res.model.eval().sample(b["points"], b["normals"], torch.Generator().manual_seed(3))
    c = model.sample(b["points"], b["normals"], torch.Generator().manual_seed(3))
    assert torch.equal(a.contact, c.contact) and torch.equal(a.part_logits, c.part_logits)


def test_a_checkpoint_without_the_new_keys_still_loads(tmp_path) -> None:
    """Files written before ``force_branch`` and ``mean_contact_force_n`` existed."""
    torch.manual_seed(0)
    model = ForceAwareGenerator(TINY_GENERATOR)
    save_checkpoint(tmp_path / "new.pt", model, ForceBins())
    ckpt = torch.load(tmp_path / "new.pt", weights_only=True)
    del ckpt["config"]["force_branch"]
    assert "mean_contact_force_n" not in ckpt
    torch.save(ckpt, tmp_path / "old.pt")
    loaded, _ = load_checkpoint(tmp_path / "old.pt")
    assert loaded.config.force_branch is True and loaded.force_vae is not None
    info = checkpoint_info(tmp_path / "old.pt")
    assert info.force_branch and info.mean_contact_force_n is None
    assert info.epochs is None and info.history == [] and info.data is None


def test_mean_contact_force_is_the_mean_over_labelled_contact_points() -> None:
    samples = [_sphere_sample(i) for i in range(3)]
    f = np.concatenate([s.force for s in samples]).astype(np.float64)
    c = np.concatenate([s.contact for s in samples]).astype(np.float64)
    want = f[c > 0.22].mean()
    # the spheres' forces are 0 on 0.22 < c <= 0.5 and 0.2 + 0.1 c above: the mean counts both
    assert 0.0 < want < f[f > 0].mean()
    assert mean_contact_force(samples) == pytest.approx(want, rel=1e-12)
    assert mean_contact_force(samples, contact_threshold=0.5) == pytest.approx(f[c > 0.5].mean())
    none = dataclasses.replace(samples[0], contact=np.zeros_like(samples[0].contact))
    assert np.isnan(mean_contact_force([none]))


def test_training_writes_the_mean_into_every_checkpoint(tmp_path) -> None:
    train = [_sphere_sample(i) for i in range(4)]
    val = [_sphere_sample(10)]
    res = train_generator(
        train, TrainConfig(epochs=2, batch_size=4), TINY_GENERATOR, save_path=tmp_path / "g.pt",
        val_samples=val, save_every=1,
    )  # fmt: skip
    want = mean_contact_force(train)  # the training samples only, not the validation ones
    assert res.mean_contact_force_n == pytest.approx(want)
    assert want != pytest.approx(mean_contact_force(train + val))
    for name in ("g.pt", "g.best.pt"):
        info = checkpoint_info(tmp_path / name)
        assert info.mean_contact_force_n == pytest.approx(want), name
        assert info.epochs is not None and len(info.history) == info.epochs, name
        assert info.machine is not None and info.data is not None, name
    best = torch.load(tmp_path / "g.best.pt", weights_only=True)
    assert "train_state" not in best and "optimizer" not in best["train_summary"]
    info = checkpoint_info(tmp_path / "g.pt")
    assert info.epochs == 2 and len(info.history) == 2 and "val_loss" in info.history[0]
    assert info.train_config is not None and info.train_config["epochs"] == 2
    assert info.machine is not None and info.machine["cpu_count"] >= 1
    assert info.data == {
        "train_samples": 4, "val_samples": 1, "train_objects": 1, "val_objects": ["object"]
    }  # fmt: skip


def test_cpu_no_force_recipe_is_cpu_without_the_branch() -> None:
    assert set(CONFIG_NAMES) == set(CONFIGS)
    cpu_train, cpu_net = CONFIGS["cpu"]
    nf_train, nf_net = CONFIGS["cpu-no-force"]
    assert nf_train == cpu_train and cpu_net.force_branch
    assert nf_net == dataclasses.replace(cpu_net, force_branch=False)
    an_train, an_net = CONFIGS["cpu-anchors"]
    anf_train, anf_net = CONFIGS["cpu-anchors-no-force"]
    assert anf_train == an_train == cpu_train and an_net.force_branch
    assert anf_net == dataclasses.replace(an_net, force_branch=False)


@pytest.mark.parametrize("recipe", ["cpu-no-force", "cpu-anchors-no-force"])
def test_cli_trains_the_no_force_recipes(tmp_path, recipe: str) -> None:
    from forcegrasp.cli import main

    samples = [dataclasses.replace(_sphere_sample(i), object=f"sphere{i % 2}") for i in range(4)]
    save_samples(tmp_path / "shard-00000.npz", samples)
    out = tmp_path / "nf.pt"
    args = ["train", str(tmp_path / "shard-00000.npz"), "--out", str(out)]
    opts = ["--config", recipe, "--epochs", "1", "--batch-size", "2", "--n-points", "128"]
    assert main([*args, *opts, "--val-fraction", "0.5"]) == 0
    model, _ = load_checkpoint(out)
    assert model.force_vae is None and model.config.hidden == 64
    assert (model.anchor_vae is not None) == (recipe == "cpu-anchors-no-force")
    from forcegrasp.model.data.reader import split_by_object

    train, val = split_by_object(samples, 0.5, seed=0)  # the split the command makes
    assert train and val
    mean = checkpoint_info(out).mean_contact_force_n
    assert mean == pytest.approx(mean_contact_force(train), rel=1e-6)
    header = (tmp_path / "nf.csv").read_text().splitlines()[0].split(",")
    assert "contact" in header and "force" not in header and "val_force" not in header


def test_export_drops_the_resume_state_and_keeps_the_records(tmp_path) -> None:
    from forcegrasp.model.generator.train import export_checkpoint

    train = [_sphere_sample(i) for i in range(2)]
    cfg = TrainConfig(epochs=2, batch_size=2)
    res = train_generator(train, cfg, TINY_GENERATOR, save_path=tmp_path / "g.pt")
    export_checkpoint(tmp_path / "g.pt", tmp_path / "ship.pt")
    assert (tmp_path / "ship.pt").stat().st_size < 0.5 * (tmp_path / "g.pt").stat().st_size
    a, b = checkpoint_info(tmp_path / "g.pt"), checkpoint_info(tmp_path / "ship.pt")
    assert (b.epochs, b.history, b.mean_contact_force_n) == (
        a.epochs,
        a.history,
        a.mean_contact_force_n,
    )
    assert b.machine == a.machine and b.train_config == a.train_config
    model, _ = load_checkpoint(tmp_path / "ship.pt")
    for k, v in res.model.state_dict().items():
        assert torch.equal(v, model.state_dict()[k]), k
    with pytest.raises(ValueError, match="no training state"):
        train_generator(train, cfg, TINY_GENERATOR, save_path=tmp_path / "ship.pt", resume=True)


@pytest.mark.parametrize("cfg", [TINY_GENERATOR, NO_FORCE])
def test_sampling_one_object_shares_the_backbone_and_matches_repeated_rows(cfg) -> None:
    torch.manual_seed(0)
    model = ForceAwareGenerator(cfg).eval()
    s = _sphere_sample(0)
    p, n = torch.as_tensor(s.points), torch.as_tensor(s.normals)
    calls = []
    model.backbone.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    one = model.sample_one_object(p, n, 3, torch.Generator().manual_seed(7))
    rep = model.sample(
        p[None].repeat(3, 1, 1), n[None].repeat(3, 1, 1), torch.Generator().manual_seed(7)
    )
    assert calls == [1, 3]  # PointNet++ ran on one copy, then on three
    assert one.contact.shape == (3, 256)
    torch.testing.assert_close(one.contact, rep.contact, rtol=0, atol=1e-6)
    torch.testing.assert_close(one.part_logits, rep.part_logits, rtol=0, atol=1e-5)
    assert (one.force_logits is None) == (rep.force_logits is None) == (not cfg.force_branch)
    if one.force_logits is not None and rep.force_logits is not None:
        torch.testing.assert_close(one.force_logits, rep.force_logits, rtol=0, atol=1e-5)
    assert not torch.equal(one.contact[0], one.contact[1])  # three different draws
