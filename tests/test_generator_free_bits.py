"""The free-bits form of the generator's KL (``losses.kl_term``): each latent dimension's first
``free_bits`` nats cost nothing, the reported ``kl`` term stays the true KL."""

from __future__ import annotations

import torch

from forcegrasp.model.generator.cvae import kl_divergence, kl_per_dim
from forcegrasp.model.generator.losses import LossWeights, kl_term
from forcegrasp.model.generator.network import GeneratorOutput


def _out(mu: torch.Tensor, logvar: torch.Tensor) -> GeneratorOutput:
    dims = kl_per_dim(mu, logvar)
    b, n = mu.shape[0], 8
    return GeneratorOutput(torch.zeros(b, n), torch.zeros(b, n, 16), None, dims.sum(-1), dims)


def test_per_dimension_kl_sums_to_the_kl() -> None:
    g = torch.Generator().manual_seed(0)
    mu, lv = torch.randn(4, 16, generator=g), torch.randn(4, 16, generator=g)
    assert torch.allclose(kl_per_dim(mu, lv).sum(-1), kl_divergence(mu, lv))
    assert bool((kl_per_dim(mu, lv) >= 0).all())


def test_free_bits_floor_each_dimension_and_stop_its_gradient_below_the_floor() -> None:
    mu = torch.tensor([[0.1, 2.0, 0.0]], requires_grad=True)  # KL_d = 0.005, 2.0, 0.0 nats
    lv = torch.zeros(1, 3)
    out = _out(mu, lv)
    plain = kl_term(out, LossWeights())
    assert torch.allclose(plain, out.kl)
    floored = kl_term(out, LossWeights(free_bits=0.25))
    assert torch.allclose(floored, torch.tensor([0.25 + 2.0 + 0.25]))
    floored.sum().backward()
    assert mu.grad is not None
    assert mu.grad[0, 0] == 0 and mu.grad[0, 2] == 0  # under the floor: free
    assert torch.isclose(mu.grad[0, 1], torch.tensor(2.0))  # d(mu^2 / 2) / d mu


def test_training_pass_reports_per_dimension_kl() -> None:
    from forcegrasp.model.generator import ForceAwareGenerator, GeneratorConfig, PointNet2Config

    torch.manual_seed(0)
    cfg = GeneratorConfig(hidden=32, pointnet=PointNet2Config(sa1=(32, 0.3, 8), sa2=(8, 0.6, 8)))
    model = ForceAwareGenerator(cfg)
    b, n = 2, 64
    pts = torch.randn(b, n, 3) * 0.05
    nrm = torch.nn.functional.normalize(torch.randn(b, n, 3), dim=-1)
    out = model(
        pts, nrm, torch.rand(b, n), torch.randint(0, 16, (b, n)),
        torch.nn.functional.one_hot(torch.randint(0, cfg.num_force_bins, (b, n)),
                                    cfg.num_force_bins).float(),
    )  # fmt: skip
    assert out.kl_dims is not None and out.kl_dims.shape == (b, 3 * cfg.latent_dim)
    assert torch.allclose(out.kl_dims.sum(-1), out.kl)
