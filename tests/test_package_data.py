"""The shipped generator checkpoints and their model card are package data: a ``build_py`` of a
copy of ``pyproject.toml`` over a minimal tree with stand-in files puts them into the build (no real
checkpoint needed)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("force_aware.pt", "no_force.pt", "MODEL_CARD.md")


def test_generator_checkpoints_and_card_are_built_into_the_package(tmp_path) -> None:
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    (tmp_path / "README.md").write_text("stand-in\n")
    gen = tmp_path / "forcegrasp" / "model" / "generator"
    (gen / "data").mkdir(parents=True)
    for pkg in (tmp_path / "forcegrasp", tmp_path / "forcegrasp" / "model", gen):
        (pkg / "__init__.py").write_text("")
    for name in SHIPPED:
        (gen / "data" / name).write_bytes(b"stand-in")
    (gen / "data" / "scratch.tmp").write_bytes(b"not package data")
    out = tmp_path / "build"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, "-c", "from setuptools import setup; setup()", "-q", "build_py",
         "-d", str(out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    built = out / "forcegrasp" / "model" / "generator" / "data"
    assert sorted(p.name for p in built.iterdir()) == sorted(SHIPPED)


def test_the_methods_look_for_the_checkpoints_where_the_package_ships_them(monkeypatch) -> None:
    from forcegrasp.model import ablations, force_aware

    monkeypatch.delenv(force_aware.CHECKPOINT_ENV, raising=False)
    monkeypatch.delenv(ablations.NO_FORCE_CHECKPOINT_ENV, raising=False)
    data = ROOT / "model" / "generator" / "data"
    assert force_aware.checkpoint_path() == data / "force_aware.pt"
    assert ablations.no_force_checkpoint_path() == data / "no_force.pt"
