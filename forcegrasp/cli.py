"""The ``forcegrasp`` command line: a thin front, one sub-command per job.

Each sub-command lives in ``forcegrasp.commands.<name>`` and exposes ``add_arguments(parser)`` and
``run(args) -> int``. Modules are imported only when their command runs, so ``forcegrasp --help``
stays fast and a missing optional dependency only affects the command that needs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# name -> one-line help. The module forcegrasp.commands.<name> implements it.
COMMANDS: dict[str, str] = {
    "hand": "inspect the hand model (default open hand or a MANO file)",
    "object": "load a mesh and report what forcegrasp makes of it",
    "generate": "generate stable grasps for a mesh",
    "evaluate": "score saved grasps against a mesh",
    "render": "draw saved grasps on their mesh to a PNG (headless)",
    "view": "write saved grasps as one offline 3D web page",
    "benchmark": "run the HO3D benchmark protocol for a method",
    "label": "force-label a dataset of grasps in MuJoCo",
    "dataset": "build generator training data (synthesize, label, keep the maps)",
    "train": "train the force-aware generator on dataset shards",
    "serve": "run the REST service (API and local workers)",
    "worker": "run queue workers (for a shared Redis queue)",
}


def _module_name(name: str) -> str:
    return "forcegrasp.commands." + name.replace("-", "_")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="forcegrasp", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = _chosen_command(sys.argv[1:])
    for name, help_text in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            importlib.import_module(_module_name(name)).add_arguments(p)
    return parser


def _chosen_command(argv: Sequence[str]) -> str | None:
    for a in argv:
        if not a.startswith("-"):
            return a if a in COMMANDS else None
    return None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    saved = sys.argv
    sys.argv = [saved[0], *argv]
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    finally:
        sys.argv = saved
    if args.version:
        from forcegrasp import __version__

        print(__version__)
        return 0
    if not args.command:
        parser.print_help()
        return 2
    module = importlib.import_module(_module_name(args.command))
    return int(module.run(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
