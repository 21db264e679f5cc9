"""Thesis §6.4 (Tables 6.7, 6.8): texture classification and illuminant tilt
estimation — best, model-based and naive cases, same distance (6.4.1, 6.4.2)
and photometric set at A for test images at B (6.4.3, 6.4.4).

A thin wrapper around ``pbrtex evaluate`` (all logic is in
:mod:`pbrtex.evaluation.recognition`); it writes the tables (CSV + Markdown),
figures and a results manifest to --out and prints the tables.

Usage::

    .venv/bin/python experiments/exp_6_4.py DATASET --out DIR [pbrtex evaluate options]

e.g. ``--config cfg.json`` with ``{"recognition": {"subimage_size": 32}}``
(options: :data:`pbrtex.evaluation.recognition.RECOGNITION_DEFAULTS`),
``--textures T1,T5``, ``--no-figures``, ``--force``.
"""

from __future__ import annotations

import sys
from typing import Sequence

IDS = ("6.4.1", "6.4.2", "6.4.3", "6.4.4")


def main(ids: Sequence[str], argv: Sequence[str] | None = None) -> None:
    """Run ``pbrtex evaluate ARGV --experiments IDS`` (exits with its status)."""
    from pbrtex.cli import main as cli

    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-e", "--experiments") or a.startswith("--experiments=") for a in args):
        sys.exit("exp: --experiments is fixed by this script")
    cli(["evaluate", *args, "--experiments", ",".join(ids)], prog_name=sys.argv[0])


if __name__ == "__main__":
    main(IDS)
