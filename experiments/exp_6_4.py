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

from evaluate_ids import main  # the script's folder is on sys.path

IDS = ("6.4.1", "6.4.2", "6.4.3", "6.4.4")

if __name__ == "__main__":
    main(IDS)
