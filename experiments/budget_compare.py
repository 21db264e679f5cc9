"""Two error budgets side by side: where a budget at another image size (or commit) reads differently.

Reads two ``budget.csv`` files written by ``experiments/error_budget.py`` (one row per
configuration, then ``thesis``) and prints Markdown: per measure and configuration present in
both, ``A → B`` (A from the first file, B from the second), and the configurations' *changes from
ideal* in each, marking where the sign of an effect's change differs between the two (the reading
"this effect pushes the measure up / down" changes) with **⇄**.  The thesis' value is shown once.

Usage::

    python experiments/budget_compare.py docs/budget_144.csv runs/budget408/budget.csv \\
        --labels "144 px" "408 px" > runs/budget408/compare.md
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click
import numpy as np
import pandas as pd

#: Measures whose change from ideal is not read as an effect (counts, the claims' total).
NOT_EFFECTS = ("claims_total",)
#: Changes smaller than this fraction of the larger |ideal| are read as "no change" (no sign).
FLAT = 0.02


def read_budget(path: Path) -> pd.DataFrame:
    """A ``budget.csv`` as a frame indexed by configuration (SystemExit naming the file when unreadable)."""
    try:
        frame = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"{path}: cannot read a budget table: {exc}") from exc
    if "configuration" not in frame or "ideal" not in set(frame["configuration"]):
        raise SystemExit(f"{path}: not a budget table (no 'configuration' column with an 'ideal' row)")
    return frame.set_index("configuration")


def _fmt(v: float) -> str:
    return "—" if not np.isfinite(v) else f"{v:.4g}"


def sign(delta: float, scale: float) -> int:
    """-1, 0 or +1: the direction of a change from ideal (0 within ``FLAT`` of ``scale`` or NaN)."""
    if not np.isfinite(delta) or abs(delta) <= FLAT * max(scale, 1e-12):
        return 0
    return 1 if delta > 0 else -1


def compare(a: pd.DataFrame, b: pd.DataFrame, labels: tuple[str, str]) -> tuple[str, list[str]]:
    """The Markdown table and the list of ``measure/configuration`` whose direction from ideal differs."""
    configs = [c for c in a.index if c in b.index and c != "thesis"]
    measures = [m for m in a.columns if m in b.columns]
    head = ["measure", *configs, "thesis"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join([":---"] + ["---:"] * (len(head) - 1)) + "|"]
    flips: list[str] = []
    for m in measures:
        cells = [f"`{m}`"]
        ia, ib = float(a.loc["ideal", m]), float(b.loc["ideal", m])
        scale = max(abs(ia) if np.isfinite(ia) else 0.0, abs(ib) if np.isfinite(ib) else 0.0)
        for c in configs:
            va, vb = float(a.loc[c, m]), float(b.loc[c, m])
            cell = f"{_fmt(va)} → {_fmt(vb)}"
            if c != "ideal" and m not in NOT_EFFECTS:
                sa, sb = sign(va - ia, scale), sign(vb - ib, scale)
                if sa != 0 and sb != 0 and sa != sb:
                    cell += " **⇄**"
                    flips.append(f"{m}/{c}")
            cells.append(cell)
        t = float(b.loc["thesis", m]) if "thesis" in b.index else math.nan
        cells.append(_fmt(t))
        lines.append("| " + " | ".join(cells) + " |")
    caption = (f"Each cell: {labels[0]} → {labels[1]}. **⇄**: the configuration moves the measure away from "
               f"`ideal` in opposite directions in the two (changes within {FLAT:.0%} of the larger |ideal| "
               "count as none).")
    return caption + "\n\n" + "\n".join(lines) + "\n", flips


@click.command()
@click.argument("first", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("second", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--labels", nargs=2, default=("first", "second"), show_default=True,
              help="Names of the two budgets in the table.")
def main(first: Path, second: Path, labels: tuple[str, str]) -> None:
    """Print FIRST and SECOND (budget.csv files) side by side as Markdown."""
    text, flips = compare(read_budget(first), read_budget(second), labels)
    sys.stdout.write(text)
    sys.stdout.write("\nDirection from ideal differs: " + (", ".join(flips) if flips else "nowhere") + ".\n")


if __name__ == "__main__":
    main()
