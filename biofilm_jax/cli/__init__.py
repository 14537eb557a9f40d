"""Command line: ``biofilm-jax <command> ...`` (host side; imports JAX lazily).

One module per command group, each with ``register(subparsers)``; this module builds
the parser from them and runs a command, printing any `errors.BiofilmError` as one line
(prefixed ``biofilm-jax:``, or the command's own ``error_prefix`` default, e.g.
``biofilm-jax analyze``), exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import BiofilmError

#: The command groups, in the order of ``--help``.
GROUPS = ("run", "bench", "stability", "continuum", "render", "analyze", "view", "sweep", "fit", "modes")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biofilm-jax",
        description="Differentiable JAX simulator of verticalizing bacterial biofilms "
        "(Beroz et al., Nature Physics 2018). Units: μm, pN, s.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in GROUPS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BiofilmError as e:
        print(f"{getattr(args, 'error_prefix', 'biofilm-jax')}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
