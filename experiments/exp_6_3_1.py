"""Accuracy of photometric stereo (thesis §6.3.1, Table 6.1 row 1, Fig. 6.6).

Test images tB at distance B against B's CPS result relit for each test light (BB), full view;
plus the naive comparison with the captured image at tilt 0°.

Usage::

    python experiments/exp_6_3_1.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.1`` (any option of that
command but ``--experiments`` is accepted, see ``evaluate_ids.py``): it writes table_6_1 (row tB vs BB), table_6_1_detail, fig_6_6_<texture> and a manifest to DIR, and prints the tables.
"""

from evaluate_ids import main  # the script's folder is on sys.path

if __name__ == "__main__":
    main(("6.3.1",))
