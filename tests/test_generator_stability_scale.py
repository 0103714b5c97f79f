"""The stability term must not drown the contact term (issue 11, the blurred contact maps).

Measured on data/v2 (``benchmarks/results/generator_recipe_s3/report.md``): at the paper's
stability weight 2, on the steps where the stability loss is active its gradient on the contact
decoder was 10-34 times the contact loss's, and the ``cpu`` recipe's network could not fit even 16
training samples (contact L1 0.35 after 300 steps, the constant-map level), against 0.19-0.20 at
weight 0 or 0.02. The check here is the same ratio on a blurred prediction of a sphere held from
below, where the stability loss is active (too little force to hold it).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_generator import _sphere_sample

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.losses import (
    LossWeights,
    contact_l1,
    generator_loss,
    stability_forces,
)
from forcegrasp.model.generator.network import GeneratorOutput
from forcegrasp.model.generator.train import CONFIGS
from forcegrasp.model.stability import stability_loss


def _two_spheres() -> tuple[
    torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, ForceBins
]:
    """Two labelled sphere samples as a batch: points, normals (2, N, 3), contact, part, force
    (2, N), and the force bins fitted to them."""
    s = [_sphere_sample(i) for i in range(2)]
    pts = torch.as_tensor(np.stack([x.points for x in s]))
    nrm = torch.as_tensor(np.stack([x.normals for x in s]))
    c = torch.as_tensor(np.stack([x.contact for x in s]))
    part = torch.as_tensor(np.stack([x.part for x in s]))
    f = torch.as_tensor(np.stack([x.force for x in s]))
    return pts, nrm, c, part, f, ForceBins.fit(f.numpy().ravel(), c.numpy().ravel())


def _contact_grads(w: LossWeights) -> tuple[float, float, float]:
    """(stability loss, |d stability part / d contact_hat|, |d contact term / d contact_hat|) on a
    blurred prediction (0.1 everywhere, bin 3 (a small force) at every point) of two spheres."""
    pts, nrm, c, part, f, bins = _two_spheres()
    c_hat = torch.full_like(c, 0.1, requires_grad=True)
    logits = torch.zeros(2, c.shape[1], bins.n_bins)
    logits[..., 3] = 3.0
    out = GeneratorOutput(c_hat, torch.zeros(2, c.shape[1], 16), logits, torch.zeros(2))
    loss, terms = generator_loss(out, bins, pts, nrm, c, part, f, torch.ones(2), 0.0, w)
    g_all = torch.autograd.grad(loss, c_hat)[0]
    l_c = contact_l1(c_hat, c, w.contact_boost).mean()
    g_c = torch.autograd.grad(l_c, c_hat)[0]
    return terms["stability"], float((g_all - g_c).norm()), float(g_c.norm())


def test_the_paper_weight_lets_the_stability_gradient_dominate_the_contact() -> None:
    stab, g_stab, g_c = _contact_grads(LossWeights(force_loss="ce", stability=2.0))
    assert stab > 0.1  # the fixture is one where the stability loss is active
    assert g_stab > 5.0 * g_c, (g_stab, g_c)  # measured: 10.9 times


def test_cpu_recipes_keep_the_stability_gradient_below_the_contact_gradient() -> None:
    for name in ("cpu", "cpu-no-force"):
        w = CONFIGS[name][0].weights
        stab, g_stab, g_c = _contact_grads(w)
        assert stab > 0.1
        assert g_stab < 0.5 * g_c, (name, w.stability, g_stab, g_c)  # measured: 0.11 at 0.02


def test_train_command_sets_the_stability_weight(tmp_path) -> None:
    from forcegrasp.cli import main
    from forcegrasp.model.data.samples import save_samples
    from forcegrasp.model.generator.train import checkpoint_info

    shard = tmp_path / "spheres.npz"
    save_samples(shard, [_sphere_sample(i) for i in range(2)])
    base = ["train", str(shard), "--config", "cpu", "--epochs", "1", "--n-points", "256"]
    assert main([*base, "--out", str(tmp_path / "a.pt")]) == 0
    assert main([*base, "--out", str(tmp_path / "b.pt"), "--stability-weight", "2"]) == 0
    for name, want in (("a.pt", 0.02), ("b.pt", 2.0)):
        cfg = checkpoint_info(tmp_path / name).train_config
        assert cfg is not None and cfg["weights"]["stability"] == want, (name, cfg)


def test_label_contact_stability_reaches_the_forces_only() -> None:
    """``stability_on="label-contact"``: the term judges F_hat on the labelled contact points, so
    it sends no gradient to the contact map, still some to the force logits, and points outside the
    labelled contact carry no force in it."""
    pts, nrm, c, part, f, bins = _two_spheres()
    grads = {}
    for on in ("predicted-contact", "label-contact"):
        c_hat = torch.full_like(c, 0.1, requires_grad=True)
        logits = torch.zeros(2, c.shape[1], bins.n_bins)
        logits[..., 0] = 1.0  # mostly the zero-force bin: too little force at any contact
        logits.requires_grad_(True)
        out = GeneratorOutput(c_hat, torch.zeros(2, c.shape[1], 16), logits, torch.zeros(2))
        w = LossWeights(force_loss="ce", stability=1.0, contact_boost=0.0, stability_on=on)
        _, terms = generator_loss(out, bins, pts, nrm, c, part, f, torch.ones(2), 0.0, w)
        assert terms["stability"] > 0.0
        l_stab = stability_loss(pts, nrm, stability_forces(
            bins.decode(torch.softmax(logits, -1)), c_hat, c, w), form="log").mean()  # fmt: skip
        g_c, g_f = torch.autograd.grad(l_stab, (c_hat, logits), allow_unused=True)
        grads[on] = (0.0 if g_c is None else float(g_c.norm()), float(g_f.norm()))
    assert grads["predicted-contact"][0] > 0.0
    assert grads["label-contact"][0] == 0.0 and grads["label-contact"][1] > 0.0
    w = LossWeights(stability_on="label-contact")
    fh = torch.ones_like(c)
    assert torch.equal(stability_forces(fh, c, c, w), (c > 0.11).to(fh.dtype))
    with pytest.raises(ValueError, match="stability_on"):
        stability_forces(fh, c, c, LossWeights(stability_on="both"))


def test_train_command_sets_where_the_stability_loss_looks(tmp_path) -> None:
    from forcegrasp.cli import main
    from forcegrasp.model.data.samples import save_samples
    from forcegrasp.model.generator.train import checkpoint_info

    shard = tmp_path / "spheres.npz"
    save_samples(shard, [_sphere_sample(i) for i in range(2)])
    args = ["train", str(shard), "--config", "cpu", "--epochs", "1", "--n-points", "256"]
    assert main([*args, "--out", str(tmp_path / "c.pt"), "--stability-on", "label-contact"]) == 0
    cfg = checkpoint_info(tmp_path / "c.pt").train_config
    assert cfg is not None and cfg["weights"]["stability_on"] == "label-contact", cfg
