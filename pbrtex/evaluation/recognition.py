"""The recognition experiments of thesis §6.4 (Tables 6.7, 6.8) and appendix A
(Tables A.1, A.2), registered as ``6.4.1`` … ``6.4.4``, ``A.4.1``, ``A.4.2``.

Protocol (thesis §5.3, §6.4.1–6.4.4; DESIGN §7–§8)
--------------------------------------------------
Distances: the test images are captured at the far distance **B**; the
"different distance" experiments (6.4.3, 6.4.4) build the model from the
photometric set at the near distance **A**.

Virtual database ("model-based" case, thesis Fig. 5.4, §6.4.1)
    4 images per texture at the *reference tilts* (default 10°, 100°, 190°,
    280°, thesis Fig. 5.5 / 6.11b), at the elevation of the test images.
    Same distance: the CPS result at B relit (:func:`pbrtex.relight.render`,
    "BB"); different distance: the direct image prediction from A's CPS
    (:func:`pbrtex.predict.direct` with ratio ``d_B/d_A``, "imaAB"; thesis
    §6.4.3 uses the direct method because it predicts images best, §6.3.2),
    which is ``H/ratio`` pixels wide: its sub-images are taken inside it.
    Pixels flagged by CPS, or that cannot be predicted (NaN), take no part in
    any co-occurrence pair (DESIGN §7, thesis §6.4.1).
Training set (sequential forward selection, thesis §6.4.1)
    "3 virtual images for each surface texture and each illuminant tilt
    angle … 600 rendered images = 25 textures × 8 illuminations × 3": 3
    sub-images per texture at each of 8 *training tilts*, drawn without
    replacement from the sub-image grid of the virtual image at that tilt
    (seeded, see ``seed``).  The thesis does not list the 8 tilts; we use
    0°, 45°, …, 315°, the only choice consistent with its test counts:
    2664 = 13 textures × 8 tilts × 9 + 12 × 16 × 9 — 12 captured tilts
    (30° steps) minus the 4 multiples of 45° leave 8, 24 tilts (15° steps)
    minus 8 leave 16 ("different tilt angles are used for training and
    testing").
Test set
    Every test image at B whose tilt is neither a reference nor a training
    tilt (nor the naive tilt): "test tilts never used for references".
    From each, the sub-images of a centred, non-overlapping grid of at most
    3 × 3 cells of ``subimage_size`` pixels (thesis: 9 sub-images of
    133 × 133 of a 400 × 400 image).
References
    One feature vector per (texture, reference tilt).  The thesis' reference
    "texture images" are whole images while its tests are 133 × 133
    sub-images; GLCM energy ``Σ P²`` of a window is biased upward by about
    ``1/n_pairs``, so whole-image references would sit systematically apart
    from sub-image tests.  Default ``reference_features = "mean"``: the mean
    of the feature vectors of the image's sub-image grid (the whole image
    used, the same window size as the tests).  ``"whole"`` (one window over
    the whole image) and ``"centre"`` (the grid cell nearest the centre) are
    the alternatives.
Recognition (thesis §5.3.2, :func:`pbrtex.classify.recognise`)
    240 features (contrast, homogeneity, energy × 4 directions × 20
    distances), standardised with the reference statistics; SFS with the
    1-NN training error as the criterion; 1-NN; the tilt of the nearest
    reference is the tilt estimate, counted correct when it equals the
    reference tilt nearest to the true tilt
    (:func:`pbrtex.classify.nearest_reference_tilt`: ±45° bins with 4
    references; the texture need not be right).
"Best" case (thesis §6.4.1, Fig. 6.12)
    The references are the *captured* images (role ``reference``) at the
    reference tilts at B; its SFS training set (the thesis does not say):
    ``best_training = "captured"`` (default) the captured images at B at
    the training tilts that exist (any role), 3 sub-images each — all 8 on
    the thesis-scale rig (24 test tilts), only 0/90/180/270° on the default
    rig (noted); the virtual training set where none exists (noted);
    ``"virtual"``: the model's virtual training set.  6.4.3 uses the same
    best case as 6.4.1 (thesis footnote to §6.4.4).
"Naive" case
    One captured image per texture at ``naive_tilt_deg`` (thesis: 0°) is the
    only reference, at B (6.4.1) or at the near distance A (6.4.3, "one
    captured from a different distance from that of the test image"); its
    SFS training set: 3 sub-images of that same image (the classifier knows
    one lighting only).  No illuminant estimate.
Feature selection criterion
    ``sfs_criterion = "texture"`` (thesis: the features "which can
    distinguish best between the different classes"): a training sub-image
    counts as an error when its nearest reference is of another texture.
    ``"texture+tilt"``: also when the nearest reference's tilt is not the
    reference tilt nearest to the training tilt.  With few textures the
    texture criterion reaches zero training error with one or two features
    and the tilt estimate is then close to chance.
The ±180° symmetry
    Contrast, homogeneity and energy (thesis Table 5.1) are unchanged when an
    image is negated (``i → L − 1 − i``) or turned by 180° (``P → Pᵀ``).  A
    shadow-free Lambertian surface lit from τ + 180° gives (to first order
    in the slopes) the negated image of light from τ, and a surface whose
    statistics do not change under a 180° turn gives the statistics of the
    turned image; so these features tell τ from τ + 180° only through what
    breaks both symmetries — cast shadows of asymmetric relief, albedo
    correlated with slope, the non-linear grey encoding.  The ``*_tilt``
    table counts how often the estimate is the opposite reference tilt.
    Appendix A's upper-triangle contrasts are built to break this (A.2.1).
Grey levels
    :func:`pbrtex.features.to_levels`: grey ``luminance``, divided by the
    white radiance (config ``white_radiance``: ``E/π``, the radiance of a
    white facet facing the light), encoded with the sRGB transfer function
    and quantised to 256 levels — what an 8-bit camera such as the thesis'
    records.  All explicit in config ``recognition``.
Small rigs
    Sub-image size default ``min(133, H // 3, W // 3)`` of the B test images
    (96 px → 32), GLCM distances the thesis' 1, 4, …, 58 that are smaller
    than the sub-image size (32 px → 1 … 31, 11 distances, 132 features).
    Every table's notes record what was used.
Tables
    ``table_6_7`` (6.4.1, 6.4.2), ``table_6_8`` (6.4.3, 6.4.4): columns
    :data:`TABLE_COLUMNS`, percent, one row per texture and a last row
    ``Overall`` (group ``all``) pooled over all test sub-images.  Also
    ``*_detail`` (one row per test sub-image and case), ``*_confusion_detail``
    and ``*_tilt_confusion_detail`` (long form) and ``*_tilt`` (illuminant
    accuracy per test tilt);
    figures ``fig_6_7_confusion`` … (texture confusion of best / model /
    naive), ``fig_6_7_tilt_confusion`` …, ``fig_6_11`` (the tilts).

Appendix A (thesis A.3, A.4)
----------------------------
8 directional upper-triangle contrasts at d = 1
(:func:`pbrtex.features.directional_contrast`), raw (no standardisation:
all 8 are the same measure).  The thesis has 4 physical patches per texture
and 24 tilts (15° steps); one patch at the 12 model tilts 0°, 30°, …, 330°
is the model, the other 3 at the other 12 tilts are the tests (36 per
texture).  Here the 4 patches are the 2 × 2 disjoint quadrants of the image
at the near distance A (the most pixels per patch); the top-left one is the
model patch.  ``model = "auto"``: the model is captured (thesis) when the
images at A include the model tilts and other test tilts (the thesis-scale
rig, 24 test tilts); otherwise (e.g. the default rig: 12 test tilts, all of
them model tilts) the model is *virtual*: A's CPS relit on the model patch
at model tilts shifted by half their step (15°, 45°, …) so that no test tilt
is a model tilt — noted in the tables.  A.4.1: each texture's tests against
its own model (:func:`pbrtex.classify.predict_tilt`); A.4.2: texture and
tilt together over all models (:func:`pbrtex.classify.classify_texture_and_tilt`),
once with every texture, once with the isotropic ones only.

Group mapping: the thesis' "anisotropic" textures (A.4: "the first 10 were
isotropic, the remaining five anisotropic"; A.5: the method assumes "that
the only anisotropy in the image is induced by the light") are structurally
oriented surfaces: our ``directional`` group.  ``isotropic`` and ``rough``
(very rough *isotropic* packings, thesis §6.2) count as isotropic.
``appendix.anisotropic`` overrides the list (e.g. to add oriented rough
textures such as spaghetti sticks).

Table A.1 (``table_A_1``): the absolute tilt error in degrees (thesis:
"average MSE", but its numbers are degrees: "an average error of 6°"), per
texture the mean over its tests, then mean and **sample** std (ddof = 1)
over the textures of a group — the thesis' 23.84 ± 28.86 overall follows
from its group rows (5.96 ± 1.85 over 10, 59.61 ± 22.57 over 5) only with
ddof = 1.  Table A.2 (``table_A_2``): texture classification in percent;
tilt error mean and sample std over all test patches (misclassified ones
included, tilt from the model of the predicted texture).

Configuration: ``config["recognition"]`` (a mapping, keys of
:data:`RECOGNITION_DEFAULTS`) and, for appendix A, ``config["appendix"]`` (a
mapping, keys of :data:`APPENDIX_DEFAULTS`): keys of
:data:`pbrtex.evaluation.DEFAULT_CONFIG` whose defaults are these two, validated
by :func:`pbrtex.evaluation.make_config` with :func:`recognition_config`.
``naive_tilt_deg``, ``elevation_deg``,
``predict``, ``white_radiance`` and ``figure_textures`` are the shared keys
of :data:`pbrtex.evaluation.DEFAULT_CONFIG`.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure as MplFigure
from numpy.typing import ArrayLike, NDArray

from .. import classify, features, predict, relight
from ..conventions import light_vector, tilt_difference
from . import Context, EvaluationError, Experiment, Figure, Result, register
from .tables import Table

__all__ = [
    "TABLE_COLUMNS",
    "CASES",
    "THESIS_REFERENCE_TILTS_DEG",
    "THESIS_TRAINING_TILTS_DEG",
    "RECOGNITION_DEFAULTS",
    "APPENDIX_DEFAULTS",
    "RecognitionConfig",
    "recognition_config",
    "default_subimage_size",
    "glcm_distances",
    "subimage_grid",
    "cell_features",
    "CaseResult",
    "ClassificationRun",
    "classification_run",
    "classification_table",
    "confusion",
    "confusion_figure",
    "AppendixRun",
    "appendix_run",
    "tilt_error_table",
    "appendix_classification_table",
]

#: Columns of ``table_6_7`` and ``table_6_8`` (percent).
TABLE_COLUMNS = ["texture", "group", "best_texture", "best_illuminant", "model_texture",
                 "model_illuminant", "naive_texture"]
#: The three reference sets compared (thesis Fig. 6.12).
CASES = ("best", "model", "naive")
#: Thesis virtual-database tilts (§6.4.1, Fig. 5.5).
THESIS_REFERENCE_TILTS_DEG = (10.0, 100.0, 190.0, 280.0)
#: Training tilts (8, see the module docstring for why these).
THESIS_TRAINING_TILTS_DEG = tuple(float(t) for t in range(0, 360, 45))

#: Options of ``config["recognition"]`` and their defaults (the one definition of them).
RECOGNITION_DEFAULTS: dict[str, Any] = {
    "levels": 256,                 # grey levels of the GLCMs (thesis: 8-bit images)
    "grey": "luminance",           # pbrtex.features.GREY_METHODS key
    "encoding": "srgb",            # "linear" | "srgb" | "gamma" (to_levels)
    "gamma": 2.2,                  # for encoding = "gamma"
    "white": None,                 # radiance of level top; None: config white_radiance (E/pi)
    "subimage_size": None,         # None: min(133, H // 3, W // 3) of the far test images
    "grid": [3, 3],                # most sub-image rows, columns per image (centred, disjoint)
    "distances": None,             # None: THESIS_DISTANCES smaller than the sub-image size
    "angles_deg": list(features.THESIS_ANGLES_DEG),
    "reference_tilts_deg": None,   # None: the dataset's reference-role tilts, else 10/100/190/280
    "training_tilts_deg": list(THESIS_TRAINING_TILTS_DEG),
    "training_subimages": 3,       # per texture and training tilt
    "reference_features": "mean",  # "mean" | "whole" | "centre"
    "best_training": "captured",   # SFS training set of the best case: "captured" | "virtual"
    "seed": 0,                     # sub-image draws of the training sets
    "sfs_criterion": "texture",    # "texture" (thesis) | "texture+tilt": 1-NN error of the training set
    "max_features": None,          # SFS limit (None: until the training error stops falling)
    "tol": 0.0,                    # SFS least error decrease
}

#: Options of ``config["appendix"]`` (appendix A) and their defaults.
APPENDIX_DEFAULTS: dict[str, Any] = {
    "distance": "A",
    "model": "auto",               # "auto" | "captured" | "virtual"
    "model_tilts_deg": [float(t) for t in range(0, 360, 30)],
    "patches": [2, 2],             # disjoint patches (rows, cols) of each image
    "model_patch": 0,              # index of the model patch (row-major)
    "d": 1,                        # co-occurrence distance of the 8 contrasts
    "flat_tol": 0.05,              # predict_tilt: skip near-flat per-feature slopes
    "clip": True,
    "anisotropic": None,           # texture ids; None: the textures of group "directional"
}

_REFERENCE_MODES = ("mean", "whole", "centre")
_APPENDIX_MODELS = ("auto", "captured", "virtual")
_NEAR, _FAR = "A", "B"


# ===================================================================== config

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
    appendix: dict[str, Any]


def _int(v: Any, name: str, lo: int, section: str = "recognition") -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < lo:
        raise EvaluationError(f"config[{section!r}][{name!r}]: expected an int >= {lo}, got {v!r}")
    return int(v)


def _tilts(v: Any, name: str, section: str = "recognition") -> tuple[float, ...]:
    try:
        t = tuple(float(x) % 360.0 for x in v)
    except (TypeError, ValueError):
        raise EvaluationError(f"config[{section!r}][{name!r}]: expected a list of tilts in degrees, "
                              f"got {v!r}") from None
    if not t or not all(np.isfinite(t)):
        raise EvaluationError(f"config[{section!r}][{name!r}]: expected finite tilts, got {v!r}")
    if len({_tkey(x) for x in t}) != len(t):
        raise EvaluationError(f"config[{section!r}][{name!r}]: duplicate tilts in {v!r}")
    return t


def _options(config: Mapping[str, Any], section: str, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``config[section]`` over ``defaults``; not a mapping or unknown keys → EvaluationError."""
    raw = config.get(section)
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise EvaluationError(f"config[{section!r}]: expected a mapping, got {raw!r}")
    unknown = sorted(set(raw) - set(defaults))
    if unknown:
        raise EvaluationError(f"config[{section!r}]: unknown key(s) {unknown}; known: {sorted(defaults)}")
    return {**defaults, **raw}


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
    c = _options(config, "recognition", RECOGNITION_DEFAULTS)
    levels = _int(c["levels"], "levels", 2)
    if levels > 65536:
        raise EvaluationError(f"config['recognition']['levels']: at most 65536, got {levels}")
    if c["grey"] not in features.GREY_METHODS:
        raise EvaluationError(f"config['recognition']['grey']: {c['grey']!r} is not one of "
                              f"{sorted(features.GREY_METHODS)}")
    if c["encoding"] not in ("linear", "srgb", "gamma"):
        raise EvaluationError(f"config['recognition']['encoding']: {c['encoding']!r} is not one of "
                              "linear, srgb, gamma")
    white = c["white"]
    if white is not None and not (isinstance(white, (int, float)) and np.isfinite(white) and white > 0):
        raise EvaluationError(f"config['recognition']['white']: expected a radiance > 0 or null, got {white!r}")
    size = None if c["subimage_size"] is None else _int(c["subimage_size"], "subimage_size", 2)
    try:
        grid = tuple(int(x) for x in c["grid"])
    except (TypeError, ValueError):
        grid = ()
    if len(grid) != 2 or min(grid) < 1:
        raise EvaluationError(f"config['recognition']['grid']: expected [rows, cols] >= 1, got {c['grid']!r}")
    dists = None
    if c["distances"] is not None:
        try:
            dists = tuple(int(d) for d in features.offsets(c["distances"], [0])[:, 1])
        except (TypeError, ValueError) as exc:
            raise EvaluationError(f"config['recognition']['distances']: {exc}") from None
    try:
        features.offsets([1], c["angles_deg"])
    except (TypeError, ValueError) as exc:
        raise EvaluationError(f"config['recognition']['angles_deg']: {exc}") from None
    ref = None if c["reference_tilts_deg"] is None else _tilts(c["reference_tilts_deg"], "reference_tilts_deg")
    train = _tilts(c["training_tilts_deg"], "training_tilts_deg")
    if c["reference_features"] not in _REFERENCE_MODES:
        raise EvaluationError(f"config['recognition']['reference_features']: {c['reference_features']!r} "
                              f"is not one of {_REFERENCE_MODES}")
    if c["best_training"] not in ("captured", "virtual"):
        raise EvaluationError(f"config['recognition']['best_training']: {c['best_training']!r} is not one of "
                              "captured, virtual")
    if c["sfs_criterion"] not in ("texture", "texture+tilt"):
        raise EvaluationError(f"config['recognition']['sfs_criterion']: {c['sfs_criterion']!r} is not one of "
                              "texture, texture+tilt")
    mf = None if c["max_features"] is None else _int(c["max_features"], "max_features", 1)
    tol = c["tol"]
    if not isinstance(tol, (int, float)) or np.isnan(tol):
        raise EvaluationError(f"config['recognition']['tol']: expected a number, got {tol!r}")
    app = _options(config, "appendix", APPENDIX_DEFAULTS)
    if app["model"] not in _APPENDIX_MODELS:
        raise EvaluationError(f"config['appendix']['model']: {app['model']!r} is not one of "
                              f"{_APPENDIX_MODELS}")
    app["model_tilts_deg"] = _tilts(app["model_tilts_deg"], "model_tilts_deg", "appendix")
    if len(app["model_tilts_deg"]) < 3:
        raise EvaluationError("config['appendix']['model_tilts_deg']: need >= 3 tilts")
    try:
        app["patches"] = tuple(int(x) for x in app["patches"])
    except (TypeError, ValueError):
        app["patches"] = ()
    if len(app["patches"]) != 2 or min(app["patches"]) < 1 or app["patches"][0] * app["patches"][1] < 2:
        raise EvaluationError("config['appendix']['patches']: expected [rows, cols] with "
                              f"at least 2 patches, got {app['patches']!r}")
    n_p = app["patches"][0] * app["patches"][1]
    if not isinstance(app["model_patch"], (int, np.integer)) or not 0 <= int(app["model_patch"]) < n_p:
        raise EvaluationError(f"config['appendix']['model_patch']: expected 0..{n_p - 1}, "
                              f"got {app['model_patch']!r}")
    _int(app["d"], "d", 1, "appendix")
    if not (isinstance(app["flat_tol"], (int, float)) and np.isfinite(app["flat_tol"]) and app["flat_tol"] >= 0):
        raise EvaluationError(f"config['appendix']['flat_tol']: expected >= 0, got {app['flat_tol']!r}")
    return RecognitionConfig(
        levels=levels, grey=c["grey"], encoding=c["encoding"], gamma=float(c["gamma"]),
        white=None if white is None else float(white), subimage_size=size, grid=grid,  # type: ignore[arg-type]
        distances=dists, angles_deg=tuple(float(a) for a in c["angles_deg"]), reference_tilts_deg=ref,
        training_tilts_deg=train, training_subimages=_int(c["training_subimages"], "training_subimages", 1),
        reference_features=c["reference_features"], best_training=c["best_training"], sfs_criterion=c["sfs_criterion"], seed=_int(c["seed"], "seed", 0), max_features=mf,
        tol=float(tol), appendix=app)


# ============================================================ pure helpers

def _tkey(tilt_deg: float) -> int:
    """Integer-degree key of a tilt in [0, 360) (the dataset's file naming)."""
    return int(round(float(tilt_deg))) % 360


def default_subimage_size(shape: tuple[int, int], thesis_size: int = 133, per_side: int = 3) -> int:
    """``min(thesis_size, H // per_side, W // per_side)``: 400 px → 133, 96 px → 32."""
    h, w = int(shape[0]), int(shape[1])
    return min(int(thesis_size), h // per_side, w // per_side)


def glcm_distances(size: int, distances: Sequence[int] | None = None) -> tuple[int, ...]:
    """GLCM distances usable in a ``size``-pixel sub-image.

    ``distances=None``: the thesis' 1, 4, …, 58 smaller than ``size``.
    Explicit distances must all be smaller than ``size``.

    Raises
    ------
    ValueError
        No distance fits, or an explicit distance is ``>= size``.
    """
    if distances is None:
        out = tuple(d for d in features.THESIS_DISTANCES if d < size)
        if not out:
            raise ValueError(f"sub-image size {size} px is too small for any GLCM distance (need >= 2 px)")
        return out
    d = tuple(int(x) for x in distances)
    big = [x for x in d if x >= size]
    if big:
        raise ValueError(f"GLCM distance(s) {big} do not fit in the {size}-px sub-images "
                         f"(largest usable distance {size - 1})")
    return d


def subimage_grid(shape: tuple[int, int], size: int, max_grid: tuple[int, int] = (3, 3)
                  ) -> list[tuple[int, int]]:
    """Top-left corners of a centred grid of disjoint ``size × size`` sub-images.

    Parameters
    ----------
    shape : (H, W)
    size : int
        Sub-image side in pixels.
    max_grid : (rows, cols)
        Most cells per column / row (thesis: 3 × 3 = 9 of a 400-px image).

    Returns
    -------
    list of (row, col), row-major; ``min(rows, H // size) · min(cols, W // size)``
    cells, the block centred (offset ``(H − n·size) // 2``).

    Raises
    ------
    ValueError
        ``size < 1`` or the image is smaller than one sub-image.
    """
    h, w = int(shape[0]), int(shape[1])
    if size < 1:
        raise ValueError(f"size: must be >= 1, got {size}")
    if h < size or w < size:
        raise ValueError(f"image of {h}x{w} px is smaller than one {size}x{size} sub-image")
    nr, nc = min(int(max_grid[0]), h // size), min(int(max_grid[1]), w // size)
    r0, c0 = (h - nr * size) // 2, (w - nc * size) // 2
    return [(r0 + i * size, c0 + j * size) for i in range(nr) for j in range(nc)]


def _levels(image: ArrayLike, cfg: RecognitionConfig, white: float, valid: ArrayLike | None,
            where: str) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    try:
        return features.to_levels(image, cfg.levels, grey=cfg.grey, white=white, encoding=cfg.encoding,
                                  gamma=cfg.gamma, valid=valid)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def cell_features(image: ArrayLike, cells: Sequence[tuple[int, int]] | None, size: int,
                  offsets: ArrayLike, cfg: RecognitionConfig, white: float, *,
                  valid: ArrayLike | None = None, where: str = "image") -> NDArray[np.float64]:
    """Thesis GLCM features of sub-images of a linear radiance image.

    Parameters
    ----------
    image : array_like, shape (H, W, 3) or (H, W)
        Linear radiance; NaN pixels are invalid.
    cells : sequence of (row, col) or None
        Top-left corners of ``size × size`` sub-images; ``None``: one window
        over the whole image.
    size : int
    offsets : array_like, shape (N, 2)
        :func:`pbrtex.features.offsets` output.
    cfg : RecognitionConfig
        Grey conversion and quantisation.
    white : float
        Radiance of the top level.
    valid : array_like of bool, shape (H, W), optional
        Further invalid pixels (e.g. flagged by CPS).
    where : str
        Names the image in error messages.

    Returns
    -------
    ndarray, shape (n_cells, 3 · N)
        :func:`pbrtex.features.cooccurrence_features` per cell (pairs only
        between valid pixels).

    Raises
    ------
    ValueError
        Naming ``where`` and the cell: no valid pixel, an empty mask in a
        cell, a cell outside the image, an offset with no valid pair.
    """
    lev, ok = _levels(image, cfg, white, valid, where)
    if cells is None:
        try:
            return features.cooccurrence_features(lev, ok, offsets, cfg.levels)[None]
        except ValueError as exc:
            raise ValueError(f"{where} (whole image): {exc}") from None
    out = []
    h, w = lev.shape
    for k, (r, c) in enumerate(cells):
        tag = f"{where}, sub-image {k} at (row {r}, col {c}) of {size}x{size} px"
        if r < 0 or c < 0 or r + size > h or c + size > w:
            raise ValueError(f"{tag}: outside the {h}x{w} image")
        try:
            out.append(features.cooccurrence_features(lev[r:r + size, c:c + size], ok[r:r + size, c:c + size],
                                                      offsets, cfg.levels))
        except ValueError as exc:
            raise ValueError(f"{tag}: {exc}") from None
    return np.stack(out)


def confusion(true: ArrayLike, pred: ArrayLike, classes: Sequence[Any]) -> NDArray[np.int64]:
    """Counts ``M[i, j]`` of samples of class ``classes[i]`` predicted as ``classes[j]``.

    Raises
    ------
    ValueError
        A label not in ``classes`` or lengths that differ.
    """
    t, p = list(true), list(pred)
    if len(t) != len(p):
        raise ValueError(f"true and pred differ in length ({len(t)} vs {len(p)})")
    index = {c: i for i, c in enumerate(classes)}
    m = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for a, b in zip(t, p):
        if a not in index or b not in index:
            raise ValueError(f"label {a if a not in index else b!r} is not one of the classes {list(classes)}")
        m[index[a], index[b]] += 1
    return m


def confusion_figure(title: str, panels: Mapping[str, tuple[NDArray[np.int64], Sequence[Any]]],
                     label: str = "texture") -> MplFigure:
    """Row-normalised confusion matrices side by side (percent of each true class).

    ``panels``: name → (counts ``(n, n)``, class labels); rows = true class.
    """
    n = max(1, len(panels))
    size = max(3.2, 0.32 * max((len(c) for _, c in panels.values()), default=4) + 1.6)
    fig = MplFigure(figsize=(size * n, size + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False)).ravel()
    im = None
    for ax, (name, (m, classes)) in zip(axes, panels.items()):
        rows = m.sum(axis=1, keepdims=True)
        pct = np.where(rows > 0, 100.0 * m / np.maximum(rows, 1), 0.0)
        im = ax.imshow(pct, vmin=0, vmax=100, cmap="viridis", interpolation="nearest")
        labels = [f"{c:g}°" if isinstance(c, (float, np.floating)) else str(c) for c in classes]
        ax.set_xticks(range(len(classes)), labels, rotation=90, fontsize=7)
        ax.set_yticks(range(len(classes)), labels, fontsize=7)
        ax.set_xlabel(f"predicted {label}")
        ax.set_ylabel(f"true {label}")
        acc = 100.0 * np.trace(m) / max(1, m.sum())
        ax.set_title(f"{name}: {acc:.1f}%", fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=list(axes), shrink=0.8, label="% of true class")
    fig.suptitle(title)
    return fig


def _seed(*parts: Any) -> list[int]:
    """A stable integer seed sequence from strings and numbers."""
    return [zlib.crc32(str(p).encode()) for p in parts]


# ====================================================== classification run

@dataclass(frozen=True)
class _Setup:
    """What one classification run (same or different distance) uses."""

    textures: tuple[str, ...]
    far: str
    near: str | None
    elevation_deg: float
    size: int
    distances: tuple[int, ...]
    offsets: NDArray[np.int64]
    names: tuple[str, ...]
    reference_tilts_deg: tuple[float, ...]
    training_tilts_deg: tuple[float, ...]
    naive_tilt_deg: float
    test_tilts: dict[str, tuple[float, ...]]
    white: float

    @property
    def key(self) -> tuple:
        """What the features of an image depend on (for caching)."""
        return (self.size, self.distances, tuple(map(tuple, self.offsets.tolist())), self.white,
                self.elevation_deg)

    @property
    def run_key(self) -> tuple:
        """Everything a case result depends on besides the config."""
        return (self.key, self.textures, self.far, self.near, self.reference_tilts_deg,
                self.training_tilts_deg, self.naive_tilt_deg, tuple(sorted(self.test_tilts.items())))


@dataclass
class CaseResult:
    """One case (best / model / naive) of a classification run.

    ``samples`` has one row per test sub-image: ``texture, group, tilt_deg,
    cell, predicted_texture, predicted_tilt_deg, true_bin_deg,
    texture_correct, illuminant_correct`` (``predicted_tilt_deg`` and
    ``illuminant_correct`` are NaN / False for the naive case, which has no
    tilt estimate).
    """

    case: str
    samples: pd.DataFrame
    selected: tuple[str, ...]
    training_error: float
    n_references: int
    n_training: int
    notes: list[str]


@dataclass
class ClassificationRun:
    """The three cases of one experiment pair (6.4.1/6.4.2 or 6.4.3/6.4.4)."""

    setup: _Setup
    cases: dict[str, CaseResult]
    skipped: list[str]


def _elevation(ctx: Context, textures: Iterable[str], d: str) -> float:
    el = sorted({round(e, 6) for t in textures for e, _ in ctx.images(t, d, "test")})
    if not el:
        raise ValueError(f"no test images at distance {d}")
    if len(el) > 1:
        raise ValueError(f"test images at distance {d} have several elevations {el} deg; set config "
                         "'elevation_deg' to choose one (the virtual database is rendered at that elevation)")
    return float(el[0])


def _shape(ctx: Context, texture: str, d: str) -> tuple[int, int]:
    def compute() -> tuple[int, int]:
        e, t = ctx.images(texture, d, "test")[0]
        return tuple(ctx.image(texture, d, e, t).shape[:2])  # type: ignore[return-value]
    return ctx.memo(("rec_shape", texture, d), compute)


def _reference_tilts(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str], far: str) -> tuple[float, ...]:
    """Configured reference tilts, else every tilt of a ``reference`` image at ``far`` (any
    texture), else the thesis' 10/100/190/280."""
    if cfg.reference_tilts_deg is not None:
        return cfg.reference_tilts_deg
    found = sorted({_tkey(t) for x in textures for _, t in ctx.images(x, far, "reference")})
    return tuple(float(t) for t in found) if found else THESIS_REFERENCE_TILTS_DEG


def _setup(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str], far: str, near: str | None) -> _Setup:
    e = _elevation(ctx, textures, far)
    shapes = {t: _shape(ctx, t, far) for t in textures}
    if cfg.subimage_size is not None:
        size = cfg.subimage_size
    else:
        size = min(default_subimage_size(s) for s in shapes.values())
        if size < 2:
            t = min(shapes, key=lambda x: min(shapes[x]))
            raise ValueError(f"test images of {t}/{far} are {shapes[t][0]}x{shapes[t][1]} px: too small "
                             "for sub-images (need >= 6 px, 3 sub-images of >= 2 px a side)")
    for t, s in shapes.items():
        if s[0] < size or s[1] < size:
            raise ValueError(f"test images of {t}/{far} are {s[0]}x{s[1]} px, smaller than the "
                             f"{size}-px sub-images")
    try:
        dists = glcm_distances(size, cfg.distances)
    except ValueError as exc:
        raise ValueError(f"distance {far}: {exc}") from None
    offs = features.offsets(dists, cfg.angles_deg)
    names = tuple(features.feature_names(dists, cfg.angles_deg))
    ref = _reference_tilts(ctx, cfg, textures, far)
    naive = float(ctx.config["naive_tilt_deg"]) % 360.0
    excluded = {_tkey(t) for t in (*ref, *cfg.training_tilts_deg, naive)}
    test_tilts = {}
    for t in textures:
        tt = tuple(tilt for el, tilt in ctx.images(t, far, "test")
                   if round(el, 6) == round(e, 6) and _tkey(tilt) not in excluded)
        if not tt:
            have = sorted(_tkey(x) for _, x in ctx.images(t, far, "test"))
            raise ValueError(f"{t}/{far}: no test tilt left after excluding the reference, training and "
                             f"naive tilts {sorted(excluded)} (test tilts: {have})")
        test_tilts[t] = tt
    white = cfg.white if cfg.white is not None else ctx.white_radiance
    return _Setup(textures=tuple(textures), far=far, near=near, elevation_deg=e, size=size, distances=dists,
                  offsets=offs, names=names, reference_tilts_deg=ref, training_tilts_deg=cfg.training_tilts_deg,
                  naive_tilt_deg=naive, test_tilts=test_tilts, white=white)


def _load(ctx: Context, src: tuple, e: float, tilt: float) -> tuple[NDArray[np.float64], NDArray[np.bool_] | None, str]:
    """An image of a source: ``("captured", t, d)``, ``("relit", t, d)`` or ``("direct", t, near, far)``."""
    kind, t = src[0], src[1]
    if kind == "captured":
        d = src[2]
        where = f"captured image {t}/{d} at tilt {tilt:g}°"
        have = {_tkey(x) for el, x in ctx.dataset.images(t, d) if round(el) == round(e)}
        if _tkey(tilt) not in have:
            raise ValueError(f"{where}: no such image (the dataset has tilts {sorted(have)} at "
                             f"elevation {e:g}°)")
        return ctx.image(t, d, e, tilt), None, where
    L = light_vector(np.radians(tilt), np.radians(e))
    if kind == "relit":
        d = src[2]
        res = ctx.cps(t, d)
        return relight.render(res, L), np.asarray(res.valid, bool), f"virtual image {t}/{d}{d} at tilt {tilt:g}°"
    if kind == "direct":
        near, far = src[2], src[3]
        img = predict.direct(ctx.cps(t, near), L, ctx.ratio(t, near, far), **ctx.config["predict"])
        return img, None, f"predicted image {t}/ima{near}{far} at tilt {tilt:g}°"
    raise ValueError(f"unknown image source {src!r}")


def _features(ctx: Context, cfg: RecognitionConfig, st: _Setup, src: tuple, tilt: float,
              which: Any) -> NDArray[np.float64]:
    """Feature vectors of an image: ``which`` = "cells" (all grid cells), "whole",
    "centre", or ("draw", n, salt) (n cells drawn without replacement, seeded)."""
    def compute() -> NDArray[np.float64]:
        img, valid, where = _load(ctx, src, st.elevation_deg, tilt)
        if which == "whole":
            return cell_features(img, None, st.size, st.offsets, cfg, st.white, valid=valid, where=where)
        try:
            cells = subimage_grid(img.shape[:2], st.size, cfg.grid)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if which == "centre":
            h, w = img.shape[:2]
            k = int(np.argmin([(r + st.size / 2 - h / 2) ** 2 + (c + st.size / 2 - w / 2) ** 2 for r, c in cells]))
            cells = [cells[k]]
        elif isinstance(which, tuple) and which[0] == "draw":
            n = min(int(which[1]), len(cells))
            rng = np.random.default_rng(_seed(cfg.seed, *which[2:], *src, _tkey(tilt)))
            pick = np.sort(rng.choice(len(cells), size=n, replace=False))
            cells = [cells[i] for i in pick]
        elif which != "cells":
            raise ValueError(f"unknown sub-image selection {which!r}")
        return cell_features(img, cells, st.size, st.offsets, cfg, st.white, valid=valid, where=where)

    return ctx.memo(("rec_features", st.key, cfg.levels, cfg.grey, cfg.encoding, cfg.gamma, cfg.grid,
                     cfg.seed, src, _tkey(tilt), which), compute)


def _reference_vector(ctx: Context, cfg: RecognitionConfig, st: _Setup, src: tuple, tilt: float) -> NDArray[np.float64]:
    mode = cfg.reference_features
    X = _features(ctx, cfg, st, src, tilt, "cells" if mode == "mean" else mode)
    return X.mean(axis=0)


def _test_set(ctx: Context, cfg: RecognitionConfig, st: _Setup) -> tuple[NDArray[np.float64], pd.DataFrame]:
    def compute() -> tuple[NDArray[np.float64], pd.DataFrame]:
        X, rows = [], []
        for t in ctx.progress(st.textures, desc=f"recognition: test features at {st.far}", total=len(st.textures)):
            for tilt in st.test_tilts[t]:
                F = _features(ctx, cfg, st, ("captured", t, st.far), tilt, "cells")
                X.append(F)
                rows += [{"texture": t, "group": ctx.group(t), "tilt_deg": float(tilt), "cell": k}
                         for k in range(len(F))]
        return np.concatenate(X), pd.DataFrame(rows)
    return ctx.memo(("rec_test", st.key, st.textures, st.far, tuple(sorted(st.test_tilts.items())),
                     cfg.levels, cfg.grey, cfg.encoding, cfg.grid), compute)


def _available_tilts(ctx: Context, t: str, d: str, e: float) -> set[int]:
    return {_tkey(x) for el, x in ctx.dataset.images(t, d) if round(el) == round(e)}


def _case(ctx: Context, cfg: RecognitionConfig, st: _Setup, case: str) -> CaseResult:
    """Reference and training sets of a case, then standardise, SFS, 1-NN."""
    ref_X, ref_y, ref_t, tr_X, tr_y, tr_t = [], [], [], [], [], []
    notes: list[str] = []
    n_draw = cfg.training_subimages
    far, near = st.far, st.near
    fallback: list[str] = []
    partial: list[str] = []
    for t in st.textures:
        if case == "model":
            src = ("relit", t, far) if near is None else ("direct", t, near, far)
            ref_src = tr_src = src
            refs, trains = st.reference_tilts_deg, st.training_tilts_deg
        elif case == "best":
            ref_src = ("captured", t, far)
            refs = st.reference_tilts_deg
            have = _available_tilts(ctx, t, far, st.elevation_deg)
            trains = tuple(x for x in st.training_tilts_deg if _tkey(x) in have)
            tr_src = ref_src
            if cfg.best_training == "virtual":
                tr_src, trains = ("relit", t, far), st.training_tilts_deg
            elif not trains:
                tr_src, trains = ("relit", t, far), st.training_tilts_deg
                fallback.append(t)
            elif len(trains) < len(st.training_tilts_deg):
                partial.append(t)
            missing = [x for x in refs if _tkey(x) not in have]
            if missing:
                raise ValueError(f"best case: class {t} has no captured reference image at {far} for tilt(s) "
                                 f"{[f'{x:g}°' for x in missing]} (elevation {st.elevation_deg:g}°)")
        elif case == "naive":
            d = far if near is None else near
            ref_src = tr_src = ("captured", t, d)
            refs = trains = (st.naive_tilt_deg,)
        else:
            raise ValueError(f"unknown case {case!r}")
        for tilt in refs:
            ref_X.append(_reference_vector(ctx, cfg, st, ref_src, tilt))
            ref_y.append(t)
            ref_t.append(float(tilt))
        for tilt in trains:
            F = _features(ctx, cfg, st, tr_src, tilt, ("draw", n_draw, case))
            tr_X.append(F)
            tr_y += [t] * len(F)
            tr_t += [float(tilt)] * len(F)
    if case == "best":
        notes.append(f"best: SFS training sub-images {'virtual (relit CPS at ' + far + ')' if cfg.best_training == 'virtual' else 'captured at ' + far}")
    if partial:
        notes.append(f"best case: only some training tilts are captured for {', '.join(partial)}; their SFS "
                     "training set uses those")
    if fallback:
        notes.append(f"best case: no captured image at the training tilts for {', '.join(fallback)}; their SFS "
                     "training sub-images are virtual (relit CPS)")
    test_X, samples = _test_set(ctx, cfg, st)
    R, T = np.stack(ref_X), np.concatenate(tr_X)
    ref_lab, tr_lab = np.array(ref_y, dtype=object), np.array(tr_y, dtype=object)
    if cfg.sfs_criterion == "texture+tilt" and case != "naive":
        # a training sub-image is right only if its nearest reference has its texture and the
        # reference tilt nearest to its own tilt
        bins = np.radians(st.reference_tilts_deg)
        rbin = np.round(np.degrees(classify.nearest_reference_tilt(np.radians(ref_t), bins)) % 360, 6)
        tbin = np.round(np.degrees(classify.nearest_reference_tilt(np.radians(tr_t), bins)) % 360, 6)
        ref_lab = np.array([f"{a}|{b:g}" for a, b in zip(ref_y, rbin)], dtype=object)
        tr_lab = np.array([f"{a}|{b:g}" for a, b in zip(tr_y, tbin)], dtype=object)
    rec = classify.recognise(R, ref_lab, np.radians(ref_t), T, tr_lab, test_X,
                             max_features=cfg.max_features, tol=cfg.tol)
    out = samples.copy()
    out.insert(0, "case", case)
    out["predicted_texture"] = [str(x).split("|")[0] for x in rec.labels]
    truth_bin = np.degrees(classify.nearest_reference_tilt(np.radians(out["tilt_deg"].to_numpy()),
                                                           np.radians(st.reference_tilts_deg))) % 360.0
    out["true_bin_deg"] = np.round(truth_bin, 6)
    out["texture_correct"] = out["predicted_texture"].to_numpy() == out["texture"].to_numpy()
    if case == "naive":
        out["predicted_tilt_deg"] = np.nan
        out["illuminant_correct"] = False
    else:
        pt = np.degrees(np.asarray(rec.tilts)) % 360.0
        out["predicted_tilt_deg"] = np.round(pt, 6)
        out["illuminant_correct"] = np.degrees(tilt_difference(np.radians(pt), np.radians(truth_bin))) < 1e-6
    sel = tuple(st.names[i] for i in rec.selection.selected)
    return CaseResult(case=case, samples=out, selected=sel, training_error=rec.selection.error,
                      n_references=len(R), n_training=len(T), notes=notes)


def _qualifying(ctx: Context, textures: Sequence[str], far: str) -> tuple[list[str], list[str]]:
    keep, skipped = [], []
    for t in textures:
        if ctx.images(t, far, "reference"):
            keep.append(t)
        else:
            skipped.append(f"texture {t} left out of the classification: no captured reference images at {far} "
                           "(the best case needs them, and the three cases share one set of classes)")
    return keep, skipped


def classification_run(ctx: Context, textures: Sequence[str], far: str = _FAR,
                       near: str | None = None) -> ClassificationRun:
    """Run the best, model-based and naive cases (cached per context).

    Parameters
    ----------
    ctx : Context
    textures : sequence of str
        Candidate classes (textures without captured references at ``far``
        are left out, with a message in ``skipped``).
    far : str
        Distance label of the test images (thesis: B).
    near : str or None
        None: same distance (6.4.1/6.4.2, model from ``far``'s CPS); else the
        label of the photometric set the model is predicted from (6.4.3/6.4.4).

    Raises
    ------
    ValueError
        Bad images or sets, naming texture, distance and tilt (see module doc).
    """
    cfg = recognition_config(ctx.config)

    def compute() -> ClassificationRun:
        keep, skipped = _qualifying(ctx, textures, far)
        if not keep:
            raise ValueError(f"no texture has captured reference images at {far}: the best case has no "
                             "classes")
        st = _setup(ctx, cfg, keep, far, near)
        cases = {}
        for case in CASES:
            if case == "best":
                st_b = _setup(ctx, cfg, keep, far, None)
                cases[case] = ctx.memo(("rec_case", "best", st_b.run_key, repr(cfg)),
                                       lambda: _case(ctx, cfg, st_b, "best"))
            else:
                cases[case] = _case(ctx, cfg, st, case)
        return ClassificationRun(setup=st, cases=cases, skipped=skipped)

    return ctx.memo(("rec_run", tuple(textures), far, near, repr(cfg), float(ctx.config["naive_tilt_deg"]),
                     ctx.config.get("elevation_deg")), compute)


# ================================================================= tables

def _pct(x: ArrayLike) -> float:
    a = np.asarray(x, dtype=bool)
    return float(100.0 * a.mean()) if a.size else float("nan")


def classification_table(run: ClassificationRun, groups: Mapping[str, str]) -> pd.DataFrame:
    """Table 6.7 / 6.8: :data:`TABLE_COLUMNS`, one row per texture then ``Overall``.

    Percentages of the test sub-images of each texture; ``Overall`` (group
    ``all``) pools every test sub-image.
    """
    rows = []
    s = {c: r.samples for c, r in run.cases.items()}
    for t in run.setup.textures:
        row = {"texture": t, "group": groups[t]}
        for c, col in (("best", "best"), ("model", "model"), ("naive", "naive")):
            part = s[c].loc[s[c]["texture"] == t]
            row[f"{col}_texture"] = _pct(part["texture_correct"])
            if c != "naive":
                row[f"{col}_illuminant"] = _pct(part["illuminant_correct"])
        rows.append(row)
    overall = {"texture": "Overall", "group": "all"}
    for c in CASES:
        overall[f"{c}_texture"] = _pct(s[c]["texture_correct"])
        if c != "naive":
            overall[f"{c}_illuminant"] = _pct(s[c]["illuminant_correct"])
    rows.append(overall)
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def _run_notes(run: ClassificationRun, cfg: RecognitionConfig) -> list[str]:
    st = run.setup
    n_test = len(run.cases["model"].samples)
    tilts = sorted({_tkey(x) for v in st.test_tilts.values() for x in v})
    notes = [
        f"sub-images {st.size}x{st.size} px, grid at most {cfg.grid[0]}x{cfg.grid[1]} per image "
        f"(centred, disjoint); {n_test} test sub-images of {len(st.textures)} textures at test tilts "
        f"{tilts} deg, elevation {st.elevation_deg:g} deg",
        f"GLCM: {len(st.names)} features = contrast, homogeneity, energy x angles "
        f"{[int(a) for a in cfg.angles_deg]} deg x distances {list(st.distances)} px (thesis 1..58 limited "
        f"to < sub-image size); {cfg.levels} levels of {cfg.grey} grey / {st.white:g} (white radiance), "
        f"{cfg.encoding} encoding; pixels flagged by CPS or NaN excluded from the pairs",
        f"references at tilts {[f'{x:g}' for x in st.reference_tilts_deg]} deg "
        f"(reference_features={cfg.reference_features}); SFS training sets: "
        f"{cfg.training_subimages} sub-images per texture and training tilt "
        f"{[f'{x:g}' for x in st.training_tilts_deg]} deg, drawn with seed {cfg.seed}; naive reference at "
        f"tilt {st.naive_tilt_deg:g} deg at {st.far if st.near is None else st.near}",
        ("model: CPS at " + (f"{st.far} relit ({st.far}{st.far})" if st.near is None else
                              f"{st.near} predicted to {st.far} by direct image prediction (ima{st.near}{st.far})")),
    ]
    for c, r in run.cases.items():
        notes.append(f"{c}: {r.n_references} references, {r.n_training} training sub-images; SFS selected "
                     f"{len(r.selected)} feature(s) {list(r.selected)} (training error "
                     f"{100 * r.training_error:.2f}%)")
        notes += r.notes
    notes += run.skipped
    return notes


def _confusion_long(run: ClassificationRun, cases: Sequence[str], kind: str) -> pd.DataFrame:
    rows = []
    for c in cases:
        s = run.cases[c].samples
        if kind == "texture":
            true, pred, classes = s["texture"], s["predicted_texture"], list(run.setup.textures)
        else:
            true, pred = s["true_bin_deg"], s["predicted_tilt_deg"]
            classes = [round(float(x) % 360.0, 6) for x in run.setup.reference_tilts_deg]
        m = confusion(true, pred, classes)
        for i, a in enumerate(classes):
            for j, b in enumerate(classes):
                rows.append({"case": c, "kind": kind, "true": a, "predicted": b, "count": int(m[i, j])})
    return pd.DataFrame(rows, columns=["case", "kind", "true", "predicted", "count"])


def _confusion_panels(run: ClassificationRun, cases: Sequence[str], kind: str) -> dict:
    panels = {}
    for c in cases:
        s = run.cases[c].samples
        if kind == "texture":
            classes: list[Any] = list(run.setup.textures)
            m = confusion(s["texture"], s["predicted_texture"], classes)
        else:
            classes = [round(float(x) % 360.0, 6) for x in run.setup.reference_tilts_deg]
            m = confusion(s["true_bin_deg"], s["predicted_tilt_deg"], classes)
        panels[{"best": "best case", "model": "model-based", "naive": "naive case"}[c]] = (m, classes)
    return panels


def _tilt_table(run: ClassificationRun) -> pd.DataFrame:
    rows = []
    for c in ("best", "model"):
        s = run.cases[c].samples
        for tilt, part in s.groupby("tilt_deg", sort=True):
            diff = np.degrees(tilt_difference(np.radians(part["predicted_tilt_deg"].to_numpy(float)),
                                              np.radians(part["true_bin_deg"].to_numpy(float))))
            rows.append({"case": c, "tilt_deg": float(tilt), "true_bin_deg": float(part["true_bin_deg"].iloc[0]),
                         "n": len(part), "illuminant": _pct(part["illuminant_correct"]),
                         "opposite": _pct(np.abs(diff - 180.0) < 1e-6),
                         "texture": _pct(part["texture_correct"])})
    return pd.DataFrame(rows, columns=["case", "tilt_deg", "true_bin_deg", "n", "illuminant", "opposite", "texture"])


def _tilts_figure(st: _Setup) -> MplFigure:
    """Thesis Fig. 6.11: test tilts and the reference (virtual database) tilts."""
    fig = MplFigure(figsize=(7.5, 3.8), layout="constrained")
    tests = sorted({_tkey(x) for v in st.test_tilts.values() for x in v})
    for k, (name, tilts) in enumerate((("(a) test tilts", tests),
                                        ("(b) reference tilts; training tilts (x)", st.reference_tilts_deg))):
        ax = fig.add_subplot(1, 2, k + 1, projection="polar")
        th = np.radians(np.asarray(tilts, float))
        ax.scatter(th, np.ones_like(th), s=40, color="C0" if k == 0 else "C3", zorder=3)
        for x in th:
            ax.plot([0, x], [0, 1], color="0.6", lw=0.8)
        if k == 1:
            tr = np.radians(np.asarray(st.training_tilts_deg, float))
            ax.scatter(tr, 0.8 * np.ones_like(tr), marker="x", color="C2", zorder=3)
        ax.set_rticks([])
        ax.set_ylim(0, 1.15)
        ax.set_title(name, fontsize=10)
    fig.suptitle(f"Illuminant tilts (elevation {st.elevation_deg:g}°)")
    return fig


_CAPTION = {
    "table_6_7": ("Texture and illuminant classification rates (%) for the best, model-based and naive cases when "
                  "the photometric sets from distance B create the references for distance B (thesis Table 6.7, "
                  "experiments 6.4.1 and 6.4.2). Per texture over its test sub-images; Overall pools all. "
                  "Illuminant: the nearest reference's tilt equals the reference tilt nearest to the true tilt."),
    "table_6_8": ("Texture and illuminant classification rates (%) for the best, model-based and naive cases when "
                  "the direct image prediction creates the references for distance B from the photometric sets "
                  "from distance A (thesis Table 6.8, experiments 6.4.3 and 6.4.4); the naive reference is "
                  "captured at A. Per texture over its test sub-images; Overall pools all."),
}


def _classification_result(ctx: Context, exp: Experiment, name: str, near: str | None, part: str) -> Result:
    cfg = recognition_config(ctx.config)
    ts = ctx.textures_for(exp.requires)
    run = classification_run(ctx, ts, _FAR, near)
    groups = {t: ctx.group(t) for t in run.setup.textures}
    notes = _run_notes(run, cfg)
    table = Table(name, classification_table(run, groups), caption=_CAPTION[name], notes=notes, key=("texture",))
    tables = [table]
    figures: list[Figure] = []
    fig_stem = name.replace("table", "fig")
    draw = bool(ctx.figure_textures(run.setup.textures))  # config figure_textures = []: no figures
    if part == "texture":
        detail = pd.concat([run.cases[c].samples for c in CASES], ignore_index=True)
        tables.append(Table(f"{name}_detail", detail, caption="One row per case and test sub-image. " + table.caption,
                            notes=notes, key=("case", "texture", "tilt_deg", "cell")))
        tables.append(Table(f"{name}_confusion_detail", _confusion_long(run, CASES, "texture"),
                            caption="Texture confusion counts (rows: true texture).", key=("case", "kind", "true", "predicted")))
        if draw:
            figures.append(Figure(f"{fig_stem}_confusion", confusion_figure(
                f"Texture confusion ({'same distance B' if near is None else 'A predicted to B'})",
                _confusion_panels(run, CASES, "texture"))))
    else:
        tables.append(Table(f"{name}_tilt", _tilt_table(run),
                            caption="Illuminant (and texture) classification rate (%) per true test tilt; "
                                    "true_bin_deg is the reference tilt nearest to it; opposite: % of estimates "
                                    "180 deg from it (contrast, homogeneity and energy do not change when an image "
                                    "is negated or turned by 180 deg, so light from τ and τ + 180° is told apart "
                                    "only through what breaks that symmetry: shadows, asymmetric relief, albedo "
                                    "correlated with slope, the grey encoding).",
                            notes=notes, key=("case", "tilt_deg")))
        tables.append(Table(f"{name}_tilt_confusion_detail", _confusion_long(run, ("best", "model"), "tilt"),
                            caption="Illuminant confusion counts (rows: reference tilt nearest to the true tilt).",
                            key=("case", "kind", "true", "predicted")))
        if draw:
            figures.append(Figure(f"{fig_stem}_tilt_confusion", confusion_figure(
                f"Illuminant tilt confusion ({'same distance B' if near is None else 'A predicted to B'})",
                _confusion_panels(run, ("best", "model"), "tilt"), label="tilt bin")))
        if draw and near is None:
            figures.append(Figure("fig_6_11", _tilts_figure(run.setup)))
    return Result(tables=tables, figures=figures, skipped=list(run.skipped))


def _run_6_4_1(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_1, "table_6_7", None, "texture")


def _run_6_4_2(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_2, "table_6_7", None, "illuminant")


def _run_6_4_3(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_3, "table_6_8", _NEAR, "texture")


def _run_6_4_4(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_4, "table_6_8", _NEAR, "illuminant")


# ============================================================== appendix A

@dataclass
class AppendixRun:
    """Appendix A features.

    ``models[t]``: (tilts_deg ``(M,)``, features ``(M, 8)``) of the model
    patch; ``tests``: one row per test patch image (``texture, group,
    appendix_group, tilt_deg, patch``) with ``features`` ``(n, 8)`` in the
    same order.
    """

    models: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    tests: pd.DataFrame
    test_features: NDArray[np.float64]
    mode: str
    distance: str
    patch_size: int
    notes: list[str]


def _anisotropic(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str]) -> set[str]:
    a = cfg.appendix["anisotropic"]
    if a is None:
        return {t for t in textures if ctx.group(t) == "directional"}
    return {str(x) for x in a}


def appendix_run(ctx: Context, textures: Sequence[str]) -> AppendixRun:
    """Models and test features of appendix A (cached; see the module doc)."""
    cfg = recognition_config(ctx.config)
    app = cfg.appendix

    def compute() -> AppendixRun:
        d = str(app["distance"])
        e = _elevation(ctx, textures, d)
        white = cfg.white if cfg.white is not None else ctx.white_radiance
        aniso = _anisotropic(ctx, cfg, textures)
        model_tilts = app["model_tilts_deg"]
        mk = {_tkey(x) for x in model_tilts}
        test_avail = {t: [x for el, x in ctx.images(t, d, "test") if round(el, 6) == round(e, 6)] for t in textures}
        have = {t: _available_tilts(ctx, t, d, e) for t in textures}
        captured_ok = all(mk <= have[t] and any(_tkey(x) not in mk for x in test_avail[t]) for t in textures)
        mode = app["model"]
        notes = []
        if mode == "captured" and not captured_ok:
            bad = [t for t in textures if not (mk <= have[t] and any(_tkey(x) not in mk for x in test_avail[t]))]
            raise ValueError(f"appendix A: captured model needs images at {d} at the model tilts "
                             f"{sorted(mk)} and test images at other tilts; {bad[0]} has tilts {sorted(have[bad[0]])}")
        if mode == "auto":
            mode = "captured" if captured_ok else "virtual"
        if mode == "virtual":
            notes.append("model virtual: A's CPS relit on the model patch (the thesis captures it)")
        if mode == "virtual" and any(all(_tkey(x) in mk for x in test_avail[t]) for t in textures):
            steps = np.diff(np.sort(np.asarray(model_tilts) % 360.0))
            half = float(np.min(steps)) / 2.0 if steps.size else 15.0
            if app["model"] != "auto":
                raise ValueError(f"appendix A: every test tilt at {d} is a model tilt {sorted(mk)}; choose "
                                 "other appendix.model_tilts_deg")
            model_tilts = tuple((x + half) % 360.0 for x in model_tilts)
            mk = {_tkey(x) for x in model_tilts}
            notes.append(f"every captured test tilt is a model tilt: the virtual model uses the model tilts "
                         f"shifted by {half:g} deg")
        models, rows, F = {}, [], []
        pr, pc = app["patches"]
        size_p = None
        for t in ctx.progress(list(textures), desc="appendix A features", total=len(textures)):
            shape = _shape(ctx, t, d)
            size_p = min(shape[0] // pr, shape[1] // pc)
            if size_p <= int(app["d"]):
                raise ValueError(f"appendix A: images of {t}/{d} ({shape[0]}x{shape[1]} px) give "
                                 f"{size_p}-px patches, too small for co-occurrence distance {app['d']}")
            cells = subimage_grid(shape, size_p, (pr, pc))
            mp = int(app["model_patch"])
            src = ("captured", t, d) if mode == "captured" else ("relit", t, d)

            def patch_feats(image: Any, valid: Any, cells_: Sequence[tuple[int, int]], where: str) -> list:
                lev, ok = _levels(image, cfg, white, valid, where)
                out = []
                for r, c in cells_:
                    try:
                        out.append(features.directional_contrast(lev[r:r + size_p, c:c + size_p],
                                                                 ok[r:r + size_p, c:c + size_p], cfg.levels,
                                                                 d=int(app["d"])))
                    except ValueError as exc:
                        raise ValueError(f"{where}, patch at (row {r}, col {c}) of {size_p} px: {exc}") from None
                return out

            mt, mf = [], []
            for tilt in model_tilts:
                img, valid, where = _load(ctx, src, e, tilt)
                mt.append(float(tilt))
                mf += patch_feats(img, valid, [cells[mp]], where)
            models[t] = (np.asarray(mt), np.stack(mf))
            tests = [x for x in test_avail[t] if _tkey(x) not in mk]
            if not tests:
                raise ValueError(f"appendix A: {t}/{d} has no test tilt apart from the model tilts {sorted(mk)}")
            others = [k for k in range(len(cells)) if k != mp]
            for tilt in tests:
                img, valid, where = _load(ctx, ("captured", t, d), e, tilt)
                F += patch_feats(img, valid, [cells[k] for k in others], where)
                rows += [{"texture": t, "group": ctx.group(t),
                          "appendix_group": "anisotropic" if t in aniso else "isotropic",
                          "tilt_deg": float(tilt), "patch": k} for k in others]
        notes.insert(0, f"distance {d}, elevation {e:g} deg; {pr}x{pc} disjoint patches of {size_p} px per image, "
                        f"patch {int(app['model_patch'])} (row-major) is the model; model {mode} at tilts "
                        f"{[f'{x:g}' for x in model_tilts]} deg; 8 upper-triangle contrasts at d = {app['d']}, "
                        f"{cfg.levels} levels of {cfg.grey} grey / {white:g}, {cfg.encoding} encoding; "
                        f"anisotropic: {sorted(aniso) or 'none'}")
        return AppendixRun(models=models, tests=pd.DataFrame(rows), test_features=np.stack(F), mode=mode,
                           distance=d, patch_size=int(size_p or 0), notes=notes)

    return ctx.memo(("rec_appendix", tuple(textures), repr(cfg)), compute)


def _std(x: NDArray[np.float64]) -> float:
    return float(np.std(x, ddof=1)) if x.size > 1 else (0.0 if x.size else float("nan"))


def tilt_error_table(per_texture: pd.DataFrame) -> pd.DataFrame:
    """Table A.1 from per-texture errors (columns ``appendix_group``,
    ``mean_abs_error_deg``, ``rms_error_deg``): rows ``mean_abs_error_deg``
    (the thesis' numbers) and ``rms_error_deg``; columns mean and sample std
    over the textures of each group (NaN for an empty group)."""
    rows = []
    for measure in ("mean_abs_error_deg", "rms_error_deg"):
        row = {"measure": measure}
        for g in ("isotropic", "anisotropic", "overall"):
            v = per_texture[measure].to_numpy(float) if g == "overall" else \
                per_texture.loc[per_texture["appendix_group"] == g, measure].to_numpy(float)
            row[f"{g}_avg"] = float(np.mean(v)) if v.size else float("nan")
            row[f"{g}_std"] = _std(v)
        rows.append(row)
    return pd.DataFrame(rows, columns=["measure", "isotropic_avg", "isotropic_std", "anisotropic_avg",
                                       "anisotropic_std", "overall_avg", "overall_std"])


def _a41(ctx: Context, ar: AppendixRun, app: Mapping[str, Any]) -> pd.DataFrame:
    out = ar.tests.copy()
    pred = np.empty(len(out))
    for t, (mt, mf) in ar.models.items():
        rows = (out["texture"] == t).to_numpy()
        pred[rows] = classify.predict_tilt(mf, np.radians(mt), ar.test_features[rows],
                                           flat_tol=float(app["flat_tol"]), clip=bool(app["clip"]))
    out["predicted_tilt_deg"] = np.degrees(pred) % 360.0
    out["abs_error_deg"] = np.degrees(tilt_difference(pred, np.radians(out["tilt_deg"].to_numpy())))
    return out


def appendix_classification_table(samples: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Table A.2 from the per-test results of each set (``isotropic``, ``all``)."""
    rows = []
    label = {"isotropic": "Isotropic textures", "all": "All textures"}
    for name, s in samples.items():
        err = s["abs_error_deg"].to_numpy(float)
        rows.append({"set": label.get(name, name), "texture_classification": _pct(s["texture_correct"]),
                     "tilt_error_avg": float(np.mean(err)) if err.size else float("nan"),
                     "tilt_error_std": _std(err), "n_textures": int(s["texture"].nunique()), "n_test": len(s)})
    return pd.DataFrame(rows, columns=["set", "texture_classification", "tilt_error_avg", "tilt_error_std",
                                       "n_textures", "n_test"])


def _appendix_textures(ctx: Context, exp: Experiment) -> list[str]:
    return ctx.textures_for(exp.requires)


def _error_figure(per_test: pd.DataFrame, textures: Sequence[str]) -> MplFigure:
    """Thesis Fig. A.5: distribution of the absolute tilt error per texture."""
    n = max(1, len(textures))
    ncol = min(5, n)
    nrow = int(np.ceil(n / ncol))
    fig = MplFigure(figsize=(2.8 * ncol, 2.4 * nrow + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    bins = np.arange(0, 181, 5)
    for ax in axes[len(textures):]:
        ax.set_axis_off()
    for ax, t in zip(axes, textures):
        e = per_test.loc[per_test["texture"] == t, "abs_error_deg"].to_numpy(float)
        w = np.full(e.size, 100.0 / max(1, e.size))
        ax.hist(e, bins=bins, weights=w, color="C0")
        ax.set_title(f"{t}: mean {np.mean(e):.1f}°", fontsize=9)
        ax.set_xlabel("|tilt error| (°)", fontsize=8)
        ax.set_ylabel("% of tests", fontsize=8)
    fig.suptitle("Error of the tilt prediction (appendix A)")
    return fig


def _behaviour_figure(ar: AppendixRun, textures: Sequence[str]) -> MplFigure:
    """Thesis Fig. A.2 (b, d, f): the 8 directional contrasts of the model against tilt."""
    n = max(1, len(textures))
    ncol = min(4, n)
    nrow = int(np.ceil(n / ncol))
    fig = MplFigure(figsize=(3.4 * ncol, 2.8 * nrow + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax in axes[len(textures):]:
        ax.set_axis_off()
    for ax, t in zip(axes, textures):
        mt, mf = ar.models[t]
        o = np.argsort(mt)
        for k, a in enumerate(features.DIRECTIONS_8_DEG):
            ax.plot(mt[o], mf[o, k], marker="o", ms=2, lw=1, label=f"{a}°")
        ax.set_title(t, fontsize=9)
        ax.set_xlabel("tilt (°)", fontsize=8)
        ax.set_xticks(np.arange(0, 361, 90))
    axes[0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"Directional contrast (d = 1) of the {ar.mode} model against tilt")
    return fig


def _run_a_4_1(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    ts = _appendix_textures(ctx, EXP_A_4_1)
    ar = appendix_run(ctx, ts)
    per_test = _a41(ctx, ar, cfg.appendix)
    per_tex = (per_test.groupby("texture", sort=False)
               .agg(group=("group", "first"), appendix_group=("appendix_group", "first"), n_test=("abs_error_deg", "size"),
                    mean_abs_error_deg=("abs_error_deg", "mean"),
                    rms_error_deg=("abs_error_deg", lambda x: float(np.sqrt(np.mean(np.square(x))))),
                    max_abs_error_deg=("abs_error_deg", "max"))
               .reset_index())
    cap = ("Illuminant tilt prediction of appendix A (thesis Table A.1): absolute tilt error in degrees, per texture "
           "the mean (and RMS) over its test patches against its own model, then mean and sample std (ddof = 1) "
           "over the textures of each group.")
    tables = [Table("table_A_1", tilt_error_table(per_tex), caption=cap, notes=list(ar.notes), key=("measure",)),
              Table("table_A_1_detail", per_tex, caption="Per texture: " + cap, notes=list(ar.notes), key=("texture",)),
              Table("table_A_1_tests_detail", per_test, caption="Per test patch: true and predicted tilt (degrees).",
                    key=("texture", "tilt_deg", "patch"))]
    figs = []
    sel = ctx.figure_textures(ts)
    if sel:
        figs = [Figure("fig_A_5", _error_figure(per_test, sel)), Figure("fig_A_2", _behaviour_figure(ar, sel))]
    return Result(tables=tables, figures=figs)


def _run_a_4_2(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    app = cfg.appendix
    ts = _appendix_textures(ctx, EXP_A_4_2)
    ar = appendix_run(ctx, ts)
    sets: dict[str, pd.DataFrame] = {}
    panels = {}
    notes = list(ar.notes)
    iso = [t for t in ts if t not in _anisotropic(ctx, cfg, ts)]
    for name, members in (("isotropic", iso), ("all", list(ts))):
        if not members:
            notes.append(f"set {name}: no texture, row left out")
            continue
        rX = np.concatenate([ar.models[t][1] for t in members])
        ry = np.concatenate([[t] * len(ar.models[t][0]) for t in members])
        rt = np.radians(np.concatenate([ar.models[t][0] for t in members]))
        rows = ar.tests["texture"].isin(members).to_numpy()
        s = ar.tests.loc[rows].reset_index(drop=True).copy()
        lab, tilt, _ = classify.classify_texture_and_tilt(rX, ry, rt, ar.test_features[rows],
                                                          flat_tol=float(app["flat_tol"]), clip=bool(app["clip"]))
        s["predicted_texture"] = lab
        s["texture_correct"] = s["predicted_texture"].to_numpy() == s["texture"].to_numpy()
        s["predicted_tilt_deg"] = np.degrees(tilt) % 360.0
        s["abs_error_deg"] = np.degrees(tilt_difference(tilt, np.radians(s["tilt_deg"].to_numpy())))
        s.insert(0, "set", name)
        sets[name] = s
        panels[f"{name} textures"] = (confusion(s["texture"], s["predicted_texture"], members), members)
    cap = ("Texture classification rate (%) and absolute tilt error (degrees; mean and sample std over all test "
           "patches, misclassified ones included) when each test patch is classified against the models of every "
           "texture of the set (thesis Table A.2; the thesis calls the tilt error 'MSE').")
    tables = [Table("table_A_2", appendix_classification_table(sets), caption=cap, notes=notes, key=("set",)),
              Table("table_A_2_detail", pd.concat(list(sets.values()), ignore_index=True),
                    caption="Per test patch: " + cap, notes=notes, key=("set", "texture", "tilt_deg", "patch"))]
    figs = []
    if panels and ctx.figure_textures(ts):
        figs = [Figure("fig_A_2_confusion", confusion_figure("Texture confusion, appendix A", panels))]
    return Result(tables=tables, figures=figs)


EXP_6_4_1 = register(Experiment("6.4.1", "Texture classification, photometric and test images at the same distance",
                                frozenset({"B"}), _run_6_4_1, "Table 6.7 (texture), confusion matrices"))
EXP_6_4_2 = register(Experiment("6.4.2", "Illuminant estimation, photometric and test images at the same distance",
                                frozenset({"B"}), _run_6_4_2, "Table 6.7 (illuminant), Fig. 6.11"))
EXP_6_4_3 = register(Experiment("6.4.3", "Texture classification, photometric set at A, test images at B",
                                frozenset({"A", "B"}), _run_6_4_3, "Table 6.8 (texture), confusion matrices"))
EXP_6_4_4 = register(Experiment("6.4.4", "Illuminant estimation, photometric set at A, test images at B",
                                frozenset({"A", "B"}), _run_6_4_4, "Table 6.8 (illuminant)"))
EXP_A_4_1 = register(Experiment("A.4.1", "Appendix A: accuracy of the tilt angle prediction",
                                frozenset({"A"}), _run_a_4_1, "Table A.1, Fig. A.2, A.5"))
EXP_A_4_2 = register(Experiment("A.4.2", "Appendix A: texture classification with tilt prediction",
                                frozenset({"A"}), _run_a_4_2, "Table A.2"))
