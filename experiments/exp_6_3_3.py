"""Accuracy of surface shape prediction (thesis §6.3.3, Tables 6.2, 6.3, Fig. 6.8).

PDF and per-pixel errors of p and q, and the AASR difference, of imaAB (CPS applied to the direct
predictions at B's photometric lights) and surAB (the surface prediction) against B's CPS.

Usage::

    python experiments/exp_6_3_3.py DATASET --out DIR [--textures T1,T2] [--force] [--no-verify]

A thin wrapper around ``pbrtex evaluate DATASET --out DIR --experiments 6.3.3`` (any option of that
command but ``--experiments`` is accepted, see ``evaluate_ids.py``): it writes table_6_2, table_6_2_detail, table_6_3, registration, fig_6_8_<texture> and a manifest to DIR, and prints the tables.
"""

from evaluate_ids import main  # the script's folder is on sys.path

if __name__ == "__main__":
    main(("6.3.3",))
