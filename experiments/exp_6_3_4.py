"""Accuracy of image prediction from different distances (thesis §6.3.4, Table 6.4).

Direct predictions AC and BC from A's and B's CPS against the test images tC; tC vs CC for reference.
Skipped (with a message) for textures without distance C.

Usage::

    python experiments/exp_6_3_4.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.4`` (any option of that
command but ``--experiments`` is accepted, see ``evaluate_ids.py``): it writes table_6_4, table_6_4_detail, table_6_4_split, registration, fig_tilt_C_<texture> and a manifest to DIR, and prints the tables.
"""

from evaluate_ids import main  # the script's folder is on sys.path

if __name__ == "__main__":
    main(("6.3.4",))
