"""Write ``MODEL_CARD.md`` for a generator checkpoint, from what is recorded about it.

Run: ``python benchmarks/model_card.py CHECKPOINT [--csv TRAIN.csv] [--data data/v2]
[--quality DIR/generator_quality.json] [--out MODEL_CARD.md]``

Sources: the checkpoint (``checkpoint_info``: network config, recipe, epochs, per-epoch history,
training mean contact force, data counts and held-out objects, the machine that trained it), the
training CSV of ``forcegrasp train`` (seconds per epoch; default ``<checkpoint stem>.csv`` beside it,
or the ``.best`` stem's), the data folder's counts (``forcegrasp dataset --summary``; read only),
the generator-quality JSON of ``benchmarks/generator_quality.py``, and the machine writing the card.
The card goes beside the checkpoint unless ``--out`` says otherwise: ``MODEL_CARD.md`` for
``force_aware.pt`` (the shipped generator), ``MODEL_CARD.<stem>.md`` for any other file (e.g.
``no_force.pt``), so the two shipped checkpoints keep a card each. The "Known limits" section is
written by hand: an existing card's section is kept word for word when the card is written again.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

LIMITS_HEADING = "## Known limits"
LIMITS_PLACEHOLDER = (
    "_Not written yet: this section is written by hand (what the numbers above do not show, "
    "where the generator is known to fail). Writing the card again keeps it._"
)


def read_csv(path: Path) -> list[dict[str, float]]:
    """The per-epoch rows of a ``forcegrasp train`` CSV (values as floats)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(fh)]


def default_csv(ckpt: Path) -> Path | None:
    """``<stem>.csv`` beside the checkpoint; for ``x.best.pt`` also ``x.csv``."""
    stem = ckpt.name.removesuffix(ckpt.suffix)
    for cand in (
        ckpt.with_name(f"{stem}.csv"),
        ckpt.with_name(f"{stem.removesuffix('.best')}.csv"),
    ):
        if cand.is_file():
            return cand
    return None


def default_card_path(ckpt: Path) -> Path:
    stem = ckpt.name.removesuffix(ckpt.suffix)
    return ckpt.with_name("MODEL_CARD.md" if stem == "force_aware" else f"MODEL_CARD.{stem}.md")


def data_summary(folder: Path) -> dict[str, Any]:
    """``forcegrasp dataset --summary`` of ``folder`` (read only, so safe while a build writes)."""
    from forcegrasp.model.data.folder import DatasetFolder

    s = DatasetFolder(folder).summary()  # read only: safe on a folder being built
    s.pop("per_object", None)
    return s


def kept_limits(card: Path) -> str | None:
    """The hand-written "Known limits" section of an existing card (to the next ``## `` heading)."""
    if not card.is_file():
        return None
    text = card.read_text(encoding="utf-8")
    start = text.find(LIMITS_HEADING)
    if start < 0:
        return None
    body = text[start + len(LIMITS_HEADING) :]
    end = body.find("\n## ")
    body = (body if end < 0 else body[:end]).strip("\n")
    return body if body.strip() else None


def _fmt(v: Any, nd: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return str(v)


def _kv_table(d: dict[str, Any], key: str = "field") -> list[str]:
    lines = [f"| {key} | value |", "|---|---|"]
    for k, v in d.items():
        lines.append(f"| {k} | {_fmt(v) if not isinstance(v, dict | list) else json.dumps(v)} |")
    return lines


def card_text(
    ckpt: Path,
    csv_rows: list[dict[str, float]] | None,
    csv_path: Path | None,
    data: dict[str, dict[str, Any]],
    quality: dict[str, Any] | None,
    quality_path: Path | None,
    limits: str | None,
) -> str:
    """The card as markdown (see the module docstring)."""
    import torch

    from forcegrasp.model.generator.train import checkpoint_info

    info = checkpoint_info(ckpt)
    size = ckpt.stat().st_size
    resumable = "train_state" in torch.load(ckpt, map_location="cpu", weights_only=True)
    sha = hashlib.sha256(ckpt.read_bytes()).hexdigest()
    methods = "`force-aware` and `avg-force`" if info.force_branch else "`no-force`"
    lines = [
        f"# Model card: `{ckpt.name}`",
        "",
        f"Written by `benchmarks/model_card.py` on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC "
        f"(command: `{' '.join(['python', 'benchmarks/model_card.py', *sys.argv[1:]])}`).",
        "",
        "## What it is",
        "",
        (
            "The force-aware contact generator of the paper (PointNet++ object features, "
            "successive cVAEs for contact likelihood, hand part"
            if info.config.get("contact_decoder", "cvae") == "cvae"
            else "The force-aware contact generator, **with the anchor decoder** in place of the "
            "paper's contact and part cVAEs (PointNet++ object features; one cVAE places an "
            "anchor per hand part and gives the contact and part maps, `model/generator/anchors.py`"
        )
        + (
            "; then the paper's normal-force bin cVAE"
            if info.force_branch
            else "; trained **without the force branch**"
        )
        + f"), served by the methods {methods}.",
        "",
        f"- file: {size / 1e6:.2f} MB, sha256 `{sha}`"
        + (
            " (it holds the resume state, optimiser moments included: "
            "`forcegrasp.model.generator.train.export_checkpoint` writes the copy to ship)"
            if resumable
            else ""
        ),
        f"- training mean contact force (the average predictor's value): "
        f"{_fmt(info.mean_contact_force_n)} N",
        "",
        "## Training",
        "",
    ]
    rows = csv_rows if csv_rows else info.history  # the CSV covers every epoch of the run
    val = [r["val_loss"] for r in rows if "val_loss" in r]
    best_epoch = 1 + min(range(len(val)), key=lambda i: val[i]) if val else None
    lines += [
        f"- these weights: after epoch {_fmt(info.epochs)}"
        + (f" (the recipe: {info.train_config['epochs']} epochs)" if info.train_config else ""),
        f"- best validation loss of the run: {_fmt(min(val) if val else None)}"
        + (f" at epoch {best_epoch}" if best_epoch else ""),
    ]
    if csv_rows:
        secs = [r["seconds"] for r in csv_rows if "seconds" in r]
        if secs:
            lines.append(
                f"- training time (CSV `{csv_path}`): {sum(secs) / 60:.1f} min over {len(secs)} "
                f"epochs, {sum(secs) / len(secs):.0f} s per epoch"
                + (
                    f"; {sum(secs[:best_epoch]) / 60:.1f} min to the best validation loss"
                    if best_epoch and best_epoch <= len(secs)
                    else ""
                )
            )
    m = info.machine
    lines.append(
        "- trained on: "
        + (
            f"{m.get('platform')}, {m.get('processor')}, {m.get('cpu_count')} cores, "
            f"{m.get('torch_threads')} torch threads, Python {m.get('python')}, torch "
            f"{m.get('torch')}"
            if m
            else "not recorded in the checkpoint"
        )
    )
    lines += ["", "Network (`GeneratorConfig`):", "", *_kv_table(info.config)]
    if info.train_config:
        lines += ["", "Recipe (`TrainConfig`):", "", *_kv_table(info.train_config)]
    if rows:
        cols = [c for c in ("loss", "contact", "part", "force", "stability", "kl") if c in rows[0]]
        vcols = [f"val_{c}" for c in cols if f"val_{c}" in rows[0]]
        lines += [
            "",
            "Losses per epoch (training, then validation on held-out objects"
            + (", from the CSV):" if csv_rows else "):"),
            "",
            "| epoch | " + " | ".join(cols + vcols) + " |",
            "|---" * (1 + len(cols) + len(vcols)) + "|",
        ]
        for i, r in enumerate(rows):
            ep = int(r.get("epoch", i + 1))  # the CSV's own epoch numbers (a resumed run appends)
            lines.append(f"| {ep} | " + " | ".join(_fmt(r.get(c)) for c in cols + vcols) + " |")
    lines += ["", "## Data", ""]
    d = info.data
    if d:
        lines += [
            f"- trained on {d.get('train_samples')} samples of {d.get('train_objects')} objects; "
            f"validated on {d.get('val_samples')} samples of {len(d.get('val_objects', []))} "
            f"held-out objects ({', '.join(d.get('val_objects', []))})",
        ]
    else:
        lines.append("- the checkpoint records no data counts (written before they were kept)")
    for folder, s in data.items():
        lines += [
            "",
            f"The data folder `{folder}` when the card was written (it may have grown since the "
            "training run):",
            "",
            *_kv_table(s),
        ]
    lines += ["", "## Quality", ""]
    if quality is None:
        lines.append(
            "Not measured: run `python benchmarks/generator_quality.py CHECKPOINT --data ... "
            "--out DIR` and pass `--quality DIR/generator_quality.json`."
        )
    else:
        if quality.get("checkpoint_sha256") != sha:
            lines.append(
                "**The quality numbers below were measured on another file** (sha256 "
                f"`{str(quality.get('checkpoint_sha256'))[:16]}`, this one `{sha[:16]}`).\n"
            )
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from generator_quality import to_markdown

        body = to_markdown(quality).split("\n")
        lines.append(f"From `{quality_path}`:")
        lines += [("#" + ln if ln.startswith("#") else ln) for ln in body[1:]]
    lines += [
        "",
        "## Card written on",
        "",
        f"{platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}.",
        "",
        LIMITS_HEADING,
        "",
        limits if limits is not None else LIMITS_PLACEHOLDER,
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--csv", type=Path, default=None, help="training CSV (default: beside it)")
    ap.add_argument("--data", type=Path, nargs="*", default=[], help="data set folders")
    ap.add_argument("--quality", type=Path, default=None, help="generator_quality.json")
    ap.add_argument("--out", type=Path, default=None, help="default: MODEL_CARD.md beside it")
    args = ap.parse_args(argv)
    if not args.checkpoint.is_file():
        print(f"model_card: no checkpoint at {args.checkpoint}", file=sys.stderr)
        return 2
    csv_path = args.csv or default_csv(args.checkpoint)
    csv_rows = read_csv(csv_path) if csv_path is not None and csv_path.is_file() else None
    quality = json.loads(args.quality.read_text()) if args.quality else None
    out = args.out or default_card_path(args.checkpoint)
    text = card_text(
        args.checkpoint, csv_rows, csv_path, {str(f): data_summary(f) for f in args.data},
        quality, args.quality, kept_limits(out),
    )  # fmt: skip
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
