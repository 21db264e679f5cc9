"""Accuracy of surface shape prediction from different distances (thesis §6.3.5, Tables 6.5, 6.6).

Surface predictions AC and BC against C's CPS: PDF and per-pixel errors of p and q, AASR difference.

Usage::

    python experiments/exp_6_3_5.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.5`` (any option of that
command is accepted): it writes table_6_5, table_6_5_detail, table_6_6, registration, fig_pdf_C_<texture> and a manifest to DIR, and prints the tables.
"""

import sys

from pbrtex.cli import main

if __name__ == "__main__":
    main(["evaluate", *sys.argv[1:], "--experiments", "6.3.5"], prog_name="exp_6_3_5.py")
