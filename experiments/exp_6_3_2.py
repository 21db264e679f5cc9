"""Accuracy of image prediction when the distance changes (thesis §6.3.2, Table 6.1, Fig. 6.7, 6.13).

Direct (imaAB) and via-surface (surAB) predictions from A's CPS at ratio d_B/d_A, registered in the
B view, against the test images tB; the split of the error into its photometric-stereo part (tB vs BB)
and distance-change part (BB vs imaAB), with the ideal local model when the dataset has ground truth.

Usage::

    python experiments/exp_6_3_2.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.2`` (any option of that
command but ``--experiments`` is accepted, see ``evaluate_ids.py``): it writes table_6_1, table_6_1_detail, table_6_1_split, registration, fig_6_7_<texture>, fig_6_13 and a manifest to DIR, and prints the tables.
"""

from evaluate_ids import main  # the script's folder is on sys.path

if __name__ == "__main__":
    main(("6.3.2",))
