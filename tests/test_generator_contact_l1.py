"""The contact term of the generator's loss (``losses.contact_l1``), which the loss, the overfit
check and the quality benchmark's posterior reconstruction all use."""

from __future__ import annotations

import torch

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.losses import LossWeights, contact_l1, generator_loss
from forcegrasp.model.generator.network import GeneratorOutput


def test_weights_each_point_by_one_plus_five_times_its_label() -> None:
    label = torch.tensor([[0.0, 1.0, 0.5, 0.0]])
    pred = torch.tensor([[0.2, 0.6, 0.5, 0.0]])
    # (1 * 0.2 + 6 * 0.4 + 3.5 * 0 + 1 * 0) / 4
    assert torch.allclose(contact_l1(pred, label), torch.tensor([0.65]))
    assert torch.allclose(contact_l1(pred, label, boost=0.0), torch.tensor([0.15]))
    assert float(contact_l1(label, label)) == 0.0


def test_broadcasts_draws_against_labels_into_a_table() -> None:
    g = torch.Generator().manual_seed(0)
    draws, labels = torch.rand(3, 16, generator=g), torch.rand(2, 16, generator=g)
    table = contact_l1(draws[:, None, :], labels[None, :, :])
    assert table.shape == (3, 2)
    assert torch.allclose(table[2, 1], contact_l1(draws[2], labels[1]))


def test_is_the_loss_contact_term() -> None:
    g = torch.Generator().manual_seed(1)
    b, n = 4, 32
    contact = torch.rand(b, n, generator=g)
    out = GeneratorOutput(
        torch.rand(b, n, generator=g),
        torch.randn(b, n, 16, generator=g),
        None,
        torch.zeros(b),
        None,
    )
    for boost in (5.0, 2.0):
        _, terms = generator_loss(
            out, ForceBins(), torch.zeros(b, n, 3), torch.zeros(b, n, 3), contact,
            torch.zeros(b, n, dtype=torch.long), torch.zeros(b, n), torch.ones(b), 0.0,
            LossWeights(contact_boost=boost),
        )  # fmt: skip
        assert abs(terms["contact"] - float(contact_l1(out.contact, contact, boost).mean())) < 1e-6
