"""The options of the recognition experiments (§6.4) and of appendix A: declared once.

``config["recognition"]`` and ``config["appendix"]`` are keys of
:data:`pbrtex.evaluation.DEFAULT_CONFIG` whose defaults are
:data:`RECOGNITION_DEFAULTS` and :data:`APPENDIX_DEFAULTS`, both derived, with
their validation, from the option tables :data:`RECOGNITION_OPTIONS` and
:data:`APPENDIX_OPTIONS` (:mod:`pbrtex.evaluation.options`).
:func:`recognition_config` validates both (also done by
:func:`pbrtex.evaluation.make_config`).  ``naive_tilt_deg``, ``elevation_deg``,
``predict``, ``white_radiance`` and ``figure_textures`` are the shared keys of
:data:`pbrtex.evaluation.DEFAULT_CONFIG`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from ... import classify, features, registry
from ... import tilt  # noqa: F401  (its import registers the estimators of registry.TILT_ESTIMATORS)
from .. import options as op
from ..experiments import EvaluationError
from ..options import Option

__all__ = [
    "THESIS_REFERENCE_TILTS_DEG",
    "THESIS_TRAINING_TILTS_DEG",
    "RECOGNITION_OPTIONS",
    "APPENDIX_OPTIONS",
    "RECOGNITION_DEFAULTS",
    "APPENDIX_DEFAULTS",
    "REFERENCE_FEATURES",
    "PER_CELL_REFERENCES",
    "RecognitionConfig",
    "recognition_config",
]

#: Thesis virtual-database tilts (§6.4.1, Fig. 5.5).
THESIS_REFERENCE_TILTS_DEG = (10.0, 100.0, 190.0, 280.0)
#: Training tilts (8, see the module docstring for why these).
THESIS_TRAINING_TILTS_DEG = tuple(float(t) for t in range(0, 360, 45))


def _glcm_distances(v: Any) -> tuple[int, ...]:
    return tuple(int(d) for d in features.offsets(v, [0])[:, 1])


def _family_options(v: Any, where: str) -> dict[str, dict[str, Any]]:
    """``{family: {option: value}}``: registered families, each option one its entry declares."""
    if not isinstance(v, Mapping) or not all(isinstance(o, Mapping) for o in v.values()):
        raise EvaluationError(f"{where}: expected a mapping family -> {{option: value}}, got {v!r}")
    out = {}
    for fam, opts in v.items():
        if fam not in registry.FEATURE_FAMILIES:
            raise EvaluationError(f"{where}: unknown feature family {fam!r}; registered: "
                                  f"{', '.join(registry.FEATURE_FAMILIES.names()) or 'none'}")
        known = registry.FEATURE_FAMILIES.get(fam).options
        bad = sorted(set(opts) - set(known))
        if bad:
            raise EvaluationError(f"{where}[{fam!r}]: unknown option(s) {bad}; known: {sorted(known)}")
        out[str(fam)] = dict(opts)
    return out


def _tilt_estimator_names(v: Any, where: str) -> tuple[str, ...]:
    """Registered tilt estimators (:data:`pbrtex.registry.TILT_ESTIMATORS`), at most one of each kind;
    a sense estimator needs an axis estimator (its candidate tilt).  Empty: no estimator columns."""
    got = op.names(v, where)
    bad = [n for n in got if n not in registry.TILT_ESTIMATORS]
    if bad:
        raise EvaluationError(f"{where}: unknown tilt estimator(s) {bad}; registered: "
                              f"{', '.join(registry.TILT_ESTIMATORS.names()) or 'none'}")
    kinds = [registry.TILT_ESTIMATORS.get(n).kind for n in got]
    for k in registry.TILT_KINDS:
        if kinds.count(k) > 1:
            raise EvaluationError(f"{where}: at most one estimator of kind {k!r}, got "
                                  f"{[n for n, kk in zip(got, kinds) if kk == k]}")
    if "sense" in kinds and "axis" not in kinds:
        raise EvaluationError(f"{where}: the sense estimator {got[kinds.index('sense')]!r} needs an axis "
                              "estimator (its candidate tilt τ̂ and τ̂ + 180°)")
    return got


#: Reference vectors: one per reference image, or (per-cell modes) one per test sub-image's grid cell.
REFERENCE_FEATURES = ("mean", "whole", "centre", "same_cell", "disjoint")
#: The modes whose reference depends on the test sub-image's cell (thesis protocol variants of the tilt study).
PER_CELL_REFERENCES = ("same_cell", "disjoint")


def _angles(v: Any) -> tuple[float, ...]:
    features.offsets([1], v)
    return tuple(float(a) for a in v)


#: Options of ``config["recognition"]``: default, check, meaning (the one definition of them).
RECOGNITION_OPTIONS: dict[str, Option] = {
    "levels": Option(256, op.integer(2, 65536), "grey levels of the GLCMs (thesis: 8-bit images)"),
    "grey": Option("luminance", op.choice(sorted(features.GREY_METHODS)), "pbrtex.features.GREY_METHODS key"),
    "encoding": Option("linear", op.choice(features.ENCODINGS),
                       "transfer function of the levels (to_levels); linear: levels proportional to radiance "
                       "(docs/DESIGN.md §7, Grey levels, for why not the camera's sRGB)"),
    "gamma": Option(2.2, op.number(0.0, lo_open=True), "exponent for encoding = 'gamma'"),
    "white": Option(None, op.optional(op.number(0.0, lo_open=True)),
                    "radiance of the top level; None: config white_radiance (E/pi)"),
    "subimage_size": Option(None, op.optional(op.integer(2)),
                            "None: min(133, H // 3, W // 3) of the far test images"),
    "grid": Option([3, 3], op.pair(1), "most sub-image rows, columns per image (centred, disjoint)"),
    "distances": Option(None, op.optional(op.checked_by(_glcm_distances)),
                        "GLCM distances; None: THESIS_DISTANCES smaller than the sub-image size"),
    "angles_deg": Option(list(features.THESIS_ANGLES_DEG), op.checked_by(_angles), "GLCM directions"),
    "reference_tilts_deg": Option(None, op.optional(op.tilts()),
                                  "None: the dataset's reference-role tilts, else 10/100/190/280"),
    "training_tilts_deg": Option(list(THESIS_TRAINING_TILTS_DEG), op.tilts(), "tilts of the SFS training set"),
    "training_subimages": Option(3, op.integer(1), "per texture and training tilt"),
    "reference_features": Option("mean", op.choice(REFERENCE_FEATURES),
                                 "reference vector: mean over the grid, whole image or centre cell; per test "
                                 "sub-image: its own cell (same_cell) or the mean of the other cells (disjoint)"),
    "best_training": Option("captured", op.choice(("captured", "virtual")), "SFS training set of the best case"),
    "seed": Option(0, op.integer(0), "sub-image draws of the training sets"),
    "sfs_criterion": Option("texture", op.choice(("texture", "texture+tilt")),
                            "1-NN error of the training set: texture (thesis) or texture and tilt"),
    "max_features": Option(None, op.optional(op.integer(1)),
                           "SFS limit (None: until the training error stops falling)"),
    "tol": Option(0.0, op.number(finite=False), "SFS least error decrease"),
    "standardise": Option("zscore", op.choice(tuple(classify.STANDARDISATIONS)),
                          "per-feature scaling fitted on the references before SFS and 1-NN "
                          "(pbrtex.classify.STANDARDISATIONS: zscore, minmax, none)"),
    "features": Option(["glcm", "lbp", "gabor"], op.registered(registry.FEATURE_FAMILIES),
                       "feature families of the vectors, concatenated (pbrtex.registry.FEATURE_FAMILIES; glcm: the "
                       "thesis' contrast, homogeneity, energy; the default union: docs/DESIGN.md §7)"),
    "feature_options": Option({}, _family_options, "per family {option: value} over the family's defaults"),
    "tilt_estimators": Option(["derivative_energy_axis", "skew_sense"], _tilt_estimator_names,
                              "tilt estimators reported beside the 1-NN tilt (pbrtex.registry.TILT_ESTIMATORS: "
                              "at most one axis and one sense estimator; [] for none)"),
}

#: Options of ``config["appendix"]`` (appendix A): default, check, meaning.
APPENDIX_OPTIONS: dict[str, Option] = {
    "distance": Option("A", op.text, "distance label of the patches"),
    "model": Option("auto", op.choice(("auto", "captured", "virtual")), "where the model patch images come from"),
    "model_tilts_deg": Option([float(t) for t in range(0, 360, 30)], op.tilts(3), "tilts of the model"),
    "patches": Option([2, 2], op.pair(1, min_product=2, what="[rows, cols]"),
                      "disjoint patches (rows, cols) of each image"),
    "model_patch": Option(0, op.integer(0), "index of the model patch (row-major)"),
    "d": Option(1, op.integer(1), "co-occurrence distance of the 8 contrasts"),
    "flat_tol": Option(0.05, op.number(0.0), "predict_tilt: skip near-flat per-feature slopes"),
    "clip": Option(True, op.boolean, "predict_tilt: clip the interpolation to the model tilts"),
    "anisotropic": Option(None, op.optional(op.names), "texture ids; None: the textures of group 'directional'"),
}

#: Defaults of ``config["recognition"]`` (from :data:`RECOGNITION_OPTIONS`).
RECOGNITION_DEFAULTS: dict[str, Any] = op.defaults(RECOGNITION_OPTIONS)
#: Defaults of ``config["appendix"]`` (from :data:`APPENDIX_OPTIONS`).
APPENDIX_DEFAULTS: dict[str, Any] = op.defaults(APPENDIX_OPTIONS)


@dataclass(frozen=True)
class RecognitionConfig:
    """Validated ``recognition`` options (see :data:`RECOGNITION_DEFAULTS`) and, in
    ``appendix``, the validated ``appendix`` options (:data:`APPENDIX_DEFAULTS`)."""

    levels: int
    grey: str
    encoding: str
    gamma: float
    white: float | None
    subimage_size: int | None
    grid: tuple[int, int]
    distances: tuple[int, ...] | None
    angles_deg: tuple[float, ...]
    reference_tilts_deg: tuple[float, ...] | None
    training_tilts_deg: tuple[float, ...]
    training_subimages: int
    reference_features: str
    best_training: str
    sfs_criterion: str
    seed: int
    max_features: int | None
    tol: float
    standardise: str
    features: tuple[str, ...]
    feature_options: dict[str, dict[str, Any]]
    tilt_estimators: tuple[str, ...]
    appendix: dict[str, Any]

    def tilt_estimator(self, kind: str) -> str | None:
        """The configured tilt estimator of ``kind`` (``"axis"`` or ``"sense"``), None if none."""
        return next((n for n in self.tilt_estimators if registry.TILT_ESTIMATORS.get(n).kind == kind), None)



def recognition_config(config: Mapping[str, Any]) -> RecognitionConfig:
    """Validate ``config["recognition"]`` and ``config["appendix"]``.

    Missing keys (or a missing or null section) take :data:`RECOGNITION_DEFAULTS`
    and :data:`APPENDIX_DEFAULTS`.

    Parameters
    ----------
    config : mapping
        An evaluation config (:func:`pbrtex.evaluation.make_config` output, or
        just the two sections).

    Raises
    ------
    EvaluationError
        Unknown keys or bad values, naming the key.
    """
    rec = op.validate(config, "recognition", RECOGNITION_OPTIONS)
    app = op.validate(config, "appendix", APPENDIX_OPTIONS)
    stray = sorted(set(rec["feature_options"]) - set(rec["features"]))
    if stray:
        raise EvaluationError(f"config['recognition']['feature_options']: families {stray} are not among "
                              f"config['recognition']['features'] {list(rec['features'])}")
    n_p = app["patches"][0] * app["patches"][1]
    if app["model_patch"] >= n_p:
        raise EvaluationError(f"config['appendix']['model_patch']: expected 0..{n_p - 1}, "
                              f"got {app['model_patch']!r}")
    return RecognitionConfig(**rec, appendix=app)
