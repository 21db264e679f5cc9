"""Accuracy of surface shape prediction from different distances (thesis §6.3.5, Tables 6.5, 6.6).

Surface predictions AC and BC against C's CPS: PDF and per-pixel errors of p and q, AASR difference.

Usage::

    python experiments/exp_6_3_5.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.5`` (any option of that
command but ``--experiments`` is accepted, see ``evaluate_ids.py``): it writes table_6_5, table_6_5_detail, table_6_6, registration, fig_pdf_C_<texture> and a manifest to DIR, and prints the tables.
"""

from evaluate_ids import main  # the script's folder is on sys.path

if __name__ == "__main__":
    main(("6.3.5",))
