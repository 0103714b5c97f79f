"""``benchmarks/model_card.py``: a card from a small trained checkpoint, its CSV, a data folder and
a generator-quality run; the hand-written section survives a rewrite; the data folder is only read."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest
from generator_configs import TINY_GENERATOR
from test_generator import _sphere_sample

from forcegrasp.model.generator.train import TrainConfig, train_generator

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import model_card  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("ckpt")
    train = [_sphere_sample(i) for i in range(4)]
    val = [_sphere_sample(10 + i) for i in range(2)]
    train_generator(
        train, TrainConfig(epochs=3, batch_size=4, lr=3e-3), TINY_GENERATOR, save_path=d / "force_aware.pt",
        val_samples=val, csv_path=d / "force_aware.csv",
    )  # fmt: skip
    return d / "force_aware.pt"


def test_data_summary_reads_a_folder_without_changing_it(tmp_path) -> None:
    shutil.copy(ROOT / "data" / "seed" / "shard-00000.npz", tmp_path / "shard-00000.npz")
    staged = '{"id": "u1", "ok": true, "records": [1, 2]}\n{"id": "u2", "ok": tr'
    (tmp_path / "staging.jsonl").write_text(staged)
    s = model_card.data_summary(tmp_path)
    assert s["records"] == 240 and s["objects"] == 8 and s["staged_records"] == 2
    assert (tmp_path / "staging.jsonl").read_text() == staged  # the partial line is left alone


def test_card_from_checkpoint_csv_data_and_quality(trained, tmp_path) -> None:
    card = trained.with_name("MODEL_CARD.md")
    assert model_card.main([str(trained), "--data", str(ROOT / "data" / "seed")]) == 0
    text = card.read_text()
    assert "## Known limits" in text and model_card.LIMITS_PLACEHOLDER in text
    assert "these weights: after epoch 3 (the recipe: 3 epochs)" in text
    assert "best validation loss of the run:" in text
    assert "force_aware.csv" in text and "min over 3 epochs" in text
    assert "| records | 240 |" in text  # the data folder's count
    assert "trained on 4 samples of 1 objects" in text
    assert "Not measured" in text  # no quality JSON given
    assert "export_checkpoint" in text  # the end-of-run file holds the resume state
    rows = [ln for ln in text.splitlines() if ln.startswith("| 1 |") or ln.startswith("| 3 |")]
    assert len(rows) == 2  # the per-epoch loss table

    # the hand-written section is kept word for word when the card is written again
    mine = "- It has seen spheres only.\n- Second line."
    card.write_text(text.replace(model_card.LIMITS_PLACEHOLDER, mine))
    assert model_card.main([str(trained)]) == 0
    again = card.read_text()
    assert mine in again and model_card.LIMITS_PLACEHOLDER not in again


def test_quality_numbers_from_another_file_are_flagged(trained, tmp_path) -> None:
    quality = {
        "checkpoint": "other.pt", "checkpoint_sha256": "0" * 64, "force_branch": True,
        "mean_contact_force_n": 0.3, "held_out_objects": ["x"], "held_out_from": "checkpoint",
        "records": 1, "geometries": 1, "command": "python benchmarks/generator_quality.py",
        "machine": {"platform": "p", "cpu_count": 2}, "wall_s": 1.0,
        "sharpness": {"method_points": {"draws": 2, "max_contact_median": 0.7,
                      "parts_median": 3.0, "share_max_ge_0.5": 1.0, "share_parts_ge_3": 0.5,
                      "share_sharp": 0.5}},
        "sharpness_points": {"method_points": "all samples", "train_points": None},
        "force_error": {"given_label_contact": None, "relabelled": None, "relabel_failed": 0},
        "ho3d_keypoints": {"samples": 4, "objects": 2, "success_rate": 0.75,
                           "share_3_keypoints": 0.5},
        "timing": {},
    }  # fmt: skip
    q = tmp_path / "q.json"
    q.write_text(json.dumps(quality))
    out = tmp_path / "card.md"
    assert model_card.main([str(trained), "--quality", str(q), "--out", str(out)]) == 0
    text = out.read_text()
    assert "measured on another file" in text
    best = trained.with_name("force_aware.best.pt")  # weights and records, no resume state
    assert model_card.main([str(best), "--out", str(tmp_path / "b.md")]) == 0
    assert "export_checkpoint" not in (tmp_path / "b.md").read_text()
    assert "success 75.0 %" in text and "### Sharpness" in text


def test_default_card_names() -> None:
    assert model_card.default_card_path(Path("d/force_aware.pt")) == Path("d/MODEL_CARD.md")
    assert model_card.default_card_path(Path("d/no_force.pt")) == Path("d/MODEL_CARD.no_force.md")
