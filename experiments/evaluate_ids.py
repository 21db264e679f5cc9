"""The one entry point of the ``exp_*.py`` scripts: ``pbrtex evaluate`` with fixed experiment ids.

Each ``exp_*.py`` script is ``pbrtex evaluate DATASET --out DIR [options]
--experiments <its ids>``: every option of ``pbrtex evaluate`` is accepted
except ``--experiments`` / ``-e``, which the script fixes; giving it stops with
exit status 2 and ``<script>: error: ...`` (the same for every script).  For
any other selection of experiments use ``pbrtex evaluate --experiments``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence


def _names_experiments(arg: str) -> bool:
    return arg == "--experiments" or arg.startswith("--experiments=") or (
        arg.startswith("-e") and not arg.startswith("--"))


def main(ids: Sequence[str], argv: Sequence[str] | None = None) -> None:
    """Run ``pbrtex evaluate ARGV --experiments IDS`` and exit with its status.

    Parameters
    ----------
    ids : sequence of str
        The script's experiment ids (``pbrtex.evaluation.EXPERIMENTS`` keys).
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    from pbrtex.cli import main as cli

    prog = Path(sys.argv[0]).name
    args = list(sys.argv[1:] if argv is None else argv)
    if any(_names_experiments(a) for a in args):
        print(f"{prog}: error: --experiments is fixed by this script ({','.join(ids)}); "
              "use pbrtex evaluate --experiments for another selection", file=sys.stderr)
        sys.exit(2)
    cli(["evaluate", *args, "--experiments", ",".join(ids)], prog_name=prog)
