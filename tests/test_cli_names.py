"""One spelling per concept at the command line: ``--gravity GX,GY,GZ`` everywhere (the old
three-number form still read), ``--workers`` for worker processes, ``--return-maps`` as in REST, and
exit code 2 for a missing input file in every command."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import pytest

from forcegrasp.cli import main


def parse(argv: list[str]) -> argparse.Namespace:
    """``argv`` (command first) parsed by that command's own arguments."""
    p = argparse.ArgumentParser(prog=f"forcegrasp {argv[0]}")
    importlib.import_module(f"forcegrasp.commands.{argv[0]}").add_arguments(p)
    return p.parse_args(argv[1:])


@pytest.mark.parametrize("command", ["generate", "object", "evaluate"])
def test_gravity_is_written_one_way_in_every_command(command: str, capsys) -> None:
    base = {
        "generate": ["generate", "m.stl", "--out", "o"],
        "object": ["object", "m.stl"],
        "evaluate": ["evaluate", "g.json", "--object", "m.stl"],
    }[command]
    assert parse([*base, "--gravity", "0,1,-2"]).gravity == (0.0, 1.0, -2.0)
    assert parse([*base, "--gravity=-1,0,0"]).gravity == (-1.0, 0.0, 0.0)
    capsys.readouterr()
    assert parse([*base, "--gravity", "0", "1", "-2"]).gravity == (0.0, 1.0, -2.0)
    assert "deprecated" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse([*base, "--gravity", "1,2"])


def test_old_spellings_still_work_with_a_note(capsys) -> None:
    assert parse(["worker", "--workers", "3"]).workers == 3
    assert parse(["worker"]).workers == 1
    assert parse(["worker", "--processes", "2"]).workers == 2
    assert "--processes is deprecated: use --workers" in capsys.readouterr().err
    gen = ["generate", "m.stl", "--out", "o"]
    assert parse([*gen, "--return-maps"]).return_maps is True
    assert parse(gen).return_maps is False
    assert parse([*gen, "--maps"]).return_maps is True
    assert "--maps is deprecated" in capsys.readouterr().err


def test_a_missing_input_file_exits_2_everywhere(tmp_path: Path) -> None:
    missing = str(tmp_path / "missing.stl")
    here = tmp_path / "here.stl"
    here.write_text("solid x\nendsolid x\n")
    assert main(["object", missing]) == 2
    assert main(["generate", missing, "--out", str(tmp_path / "o")]) == 2
    assert main(["evaluate", str(tmp_path / "g.json"), "--object", str(here)]) == 2
    assert main(["label", str(tmp_path / "in.jsonl"), "--out", str(tmp_path / "o.jsonl")]) == 2
    assert main(["render", str(tmp_path / "g.json"), "--object", str(here), "--out", "x.png"]) == 2
