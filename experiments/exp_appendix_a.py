"""Thesis appendix A (Tables A.1, A.2): illuminant tilt prediction from the 8
directional upper-triangle contrasts (A.4.1) and texture classification with
tilt prediction (A.4.2).

A thin wrapper around ``pbrtex evaluate`` (all logic is in
:mod:`pbrtex.evaluation.recognition`); writes tables, figures and a results
manifest to --out and prints the tables.

Usage::

    .venv/bin/python experiments/exp_appendix_a.py DATASET --out DIR [pbrtex evaluate options]

Options of the appendix: ``{"appendix": {...}}`` in a
``--config`` JSON file (:data:`pbrtex.evaluation.recognition.APPENDIX_DEFAULTS`).
"""

from evaluate_ids import main  # the script's folder is on sys.path

IDS = ("A.4.1", "A.4.2")

if __name__ == "__main__":
    main(IDS)
