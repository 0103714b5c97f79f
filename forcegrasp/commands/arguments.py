"""Command-line arguments that several commands share, spelled one way everywhere.

- ``--gravity GX,GY,GZ``: a direction in the mesh file's frame (any length), e.g. ``0,0,-1``; a
  value that starts with a minus needs ``=``: ``--gravity=-1,0,0``. The three-number form
  ``--gravity GX GY GZ`` (once ``evaluate``'s) is still read, with a deprecation note.
- ``--mano MANO_RIGHT.pkl``: the MANO file to use instead of the open hand, default
  ``$FORCEGRASP_MANO_PATH`` (``add_mano_argument``).
- ``missing_inputs``: the one message and exit code (2) for input files that do not exist.
- ``deprecated_alias``: an old option spelling kept working (``worker --processes`` for
  ``--workers``, ``generate --maps`` for ``--return-maps``), with a note on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

GRAVITY_METAVAR = "GX,GY,GZ"


def parse_vector3(text: str) -> tuple[float, float, float]:
    """``"0,0,-1"`` -> ``(0.0, 0.0, -1.0)``; ``argparse.ArgumentTypeError`` otherwise."""
    try:
        parts = [float(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three numbers like 0,0,-1, got {text!r}"
        ) from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,-1, got {text!r}")
    return parts[0], parts[1], parts[2]


class _GravityAction(argparse.Action):
    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        vals = [values] if isinstance(values, str) else list(values or [])
        try:
            if len(vals) == 1:
                v = parse_vector3(vals[0])
            elif len(vals) == 3:
                v = parse_vector3(",".join(vals))
                _note(f"{option_string} {' '.join(vals)}: deprecated, write {','.join(vals)}")
            else:
                raise argparse.ArgumentTypeError(
                    f"expected three numbers like 0,0,-1, got {' '.join(vals)!r}"
                )
        except argparse.ArgumentTypeError as e:
            parser.error(f"argument {option_string}: {e}")
        setattr(namespace, self.dest, v)


def add_gravity_argument(
    parser: argparse.ArgumentParser,
    default: tuple[float, float, float] | None = (0.0, 0.0, -1.0),
    help: str = "gravity direction in the mesh's frame (default 0,0,-1)",
) -> None:
    """``--gravity GX,GY,GZ`` (see the module docstring) into ``args.gravity``."""
    parser.add_argument(
        "--gravity", nargs="+", action=_GravityAction, default=default,
        metavar=GRAVITY_METAVAR, help=help + "; a negative first number: --gravity=-1,0,0",
    )  # fmt: skip


def add_mano_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """``--mano MANO_RIGHT.pkl`` into ``args.mano`` (a Path or None), default
    ``$FORCEGRASP_MANO_PATH``."""
    parser.add_argument(
        "--mano", type=Path, default=os.environ.get("FORCEGRASP_MANO_PATH") or None,
        metavar="MANO_RIGHT.pkl", help=help + " (default $FORCEGRASP_MANO_PATH; else the open hand)",
    )  # fmt: skip


def missing_inputs(prog: str, *paths: Path) -> bool:
    """Print ``PROG: no such file: PATH`` for the first path that is not a file and return True
    (the command then exits 2); False when all exist."""
    for p in paths:
        if not p.is_file():
            print(f"{prog}: no such file: {p}", file=sys.stderr)
            return True
    return False


def deprecated_alias(parser: argparse.ArgumentParser, old: str, new: str, **kw: Any) -> None:
    """Accept ``old`` as a hidden, deprecated spelling of the option ``new`` (same ``dest``)."""
    dest = new.lstrip("-").replace("-", "_")

    class _Alias(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[no-untyped-def]
            _note(f"{old} is deprecated: use {new}")
            setattr(namespace, dest, True if self.nargs == 0 else values)

    parser.add_argument(
        old, dest=dest, action=_Alias, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kw
    )


def _note(text: str) -> None:
    print(f"forcegrasp: {text}", file=sys.stderr)
