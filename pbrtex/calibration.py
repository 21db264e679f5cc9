"""Calibration of captured images: flat fields, light colours, saturation and region masks.

What photometric stereo and every measure of the evaluation see is not the image as stored but
the image *calibrated*: corrected by the flat field of its light, divided by its light colour,
NaN outside the region mask.  ``pbrtex import`` corrects imported images with the same
functions (:func:`flatfield_gain`, :func:`apply_flatfield`, :func:`light_normalisers`,
:func:`saturated_codes`), and the evaluation's :class:`pbrtex.evaluation.context.Context` reads
every image through :func:`calibrate` and solves photometric stereo on :func:`photometric_set`,
so a research script that calls :func:`photometric_set` solves exactly what the pipeline solves::

    images, lights, mask, saturated = calibration.photometric_set(ds, "T15", "A")
    res = cps.solve(images, lights, mask=mask, saturated_mask=saturated)

Flat fields (datasets with records of kind ``flat``, e.g. renders with finite lamps)
    Gain ``G = flat / sin ε`` of an image's light (ε from its light vector,
    :func:`flatfield_gain`), ``corrected = image · N / G`` (:func:`apply_flatfield`) with the
    normaliser ``N`` of the mode (:data:`FLATFIELD_MODES`): ``"common"`` (default) the mean gain
    of the photometric lights of that texture and distance, ``"per-light"`` the image's own mean
    gain, ``"none"`` no correction (the recorded light colours apply).  After a correction the
    light colour is the correction's ``N / s`` (:func:`light_normalisers`), not the recorded
    ``light_colour`` (which the flat field already contains).  So an imported database and the
    rendered dataset it was exported from are evaluated alike.
Light colour
    Every image is divided by its light colour (:meth:`pbrtex.datasets.Dataset.light_colour`,
    white when none is recorded: the image is then unchanged).  For a Lambertian surface the
    division is exact (``I_c = colour_c · (E/π) ρ_c max(0, n̂·L)``): photometric stereo sees
    white light of the nominal strength whatever the lights' colours.
Saturation
    Per image (:func:`saturated_pixels`): the mask recorded on import
    (:meth:`pbrtex.datasets.Dataset.saturation_mask`: pixels at full-scale codes, before any flat
    field, which moves the clip level away from 1), for any other image the threshold
    ``saturated`` on the values *as stored* (before the white balance: a sensor clips what it
    records).
Region
    Outside the region mask (:meth:`pbrtex.datasets.Dataset.region_mask`) every image is NaN and
    photometric stereo solves nothing (``mask``).

Functions taking a dataset read it (they are the library's path from stored to usable images);
the others are pure functions on arrays.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conventions import light_key_deg
from .datasets import Dataset, DatasetError

__all__ = ["FLATFIELD_MODES", "DEFAULT_SATURATED", "flatfield_gain", "apply_flatfield", "light_normalisers",
           "saturated_codes", "light_gain", "flatfield_correction", "light_colour", "calibrate",
           "saturated_pixels", "PhotometricSet", "photometric_set", "Correction"]

#: Values of ``config["flatfield"]``: the normalisation of ``pbrtex import`` (docs/IMPORT.md), or "none".
FLATFIELD_MODES = ("common", "per-light", "none")

#: Default saturation level of stored values (linear, any channel ``>=``): the full scale of a render or of
#: decoded integer codes (the same value as :data:`pbrtex.cps.DEFAULT_SATURATED`).
DEFAULT_SATURATED = 1.0

#: Per image ``light_key_deg(elevation, tilt) -> (normaliser N (3,), colour N / s (3,))`` of a flat-field
#: correction (:func:`flatfield_correction`).
Correction = dict[tuple[int, int], tuple[NDArray[np.float64], NDArray[np.float64]]]


def flatfield_gain(flat: ArrayLike, sin_elevation: float) -> NDArray[np.float64]:
    """Relative irradiance gain of one light from its flat-field image.

    A flat white (or grey) target lit by a light of elevation ε has linear
    radiance ``∝ E(x) · c(x) · sin ε`` (irradiance pattern E, camera gain c):
    the gain is the flat field divided by ``sin ε``, so that the ``sin ε``
    factor, which the Lambertian model itself predicts, stays in the images.

    Parameters
    ----------
    flat : array_like, shape ``(H, W, 3)``
        Linear flat-field image, > 0 everywhere.
    sin_elevation : float
        ``sin ε`` of the light (``L_z`` of the unit light vector), in (0, 1].

    Returns
    -------
    ndarray, shape ``(H, W, 3)``
    """
    f = np.asarray(flat, np.float64)
    if not (0 < sin_elevation <= 1.0 + 1e-12):
        raise ValueError(f"sin_elevation must be in (0, 1], got {sin_elevation}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError("flat field must be finite and > 0 everywhere")
    return f / sin_elevation


def apply_flatfield(image: ArrayLike, gain: ArrayLike, normaliser: ArrayLike) -> NDArray[np.float32]:
    """Flat-field correction ``image · normaliser / gain``.

    Parameters
    ----------
    image : array_like, shape ``(H, W, 3)``
        Linear image.
    gain : array_like, shape ``(H, W, 3)`` or ``(3,)``
        :func:`flatfield_gain` of the image's light, or its calibrated
        per-channel intensities (``lights.csv`` columns r, g, b: a uniform gain).
    normaliser : array_like, shape ``(3,)``
        Per-channel level the gain is normalised to (for ``"common"``
        normalisation the mean gain of the photometric lights of the same
        texture and distance, so that all lights are equalised; for
        ``"per-light"`` the image's own mean gain; :func:`light_normalisers`).

    Returns
    -------
    ndarray of float32, shape ``(H, W, 3)``
    """
    return (np.asarray(image, np.float64) * np.asarray(normaliser, np.float64) / np.asarray(gain, np.float64)).astype(np.float32)


def light_normalisers(mean_gains: ArrayLike, photometric: ArrayLike, mode: str = "common"
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Normaliser and resulting light colour of each image of one texture and distance.

    Image i, lit by a light of per-channel gain ``G_i`` (flat field over
    ``sin ε``, or calibrated intensities), is corrected to
    ``image · N_i / G_i`` (:func:`apply_flatfield`).  In the corrected image a
    white facet facing the light has radiance ∝ ``N_i``: ``N_i`` is the
    light's colour and strength after the correction.  With ``s`` the channel
    mean of the photometric lights' mean gain ``M = mean_{k photometric} ḡ_k``
    (``ḡ_k`` the pixel mean of ``G_k``), the recorded light colour is
    ``N_i / s``, so the photometric lights' colours average to channel mean 1
    (the dataset's nominal white light has the grey level ``s``).

    Parameters
    ----------
    mean_gains : array_like, shape ``(n, 3)``
        ``ḡ_i``, each > 0.
    photometric : array_like of bool, shape ``(n,)``
        The images of the photometric set (at least one).
    mode : {"common", "per-light"}
        ``"common"``: ``N_i = M`` for every image, which equalises the lights
        (they then share the colour ``M / s``); ``"per-light"``:
        ``N_i = ḡ_i``, spatial correction only (each light keeps its colour
        and strength ``ḡ_i / s``).

    Returns
    -------
    normaliser : ndarray, shape ``(n, 3)``
        ``N_i``.
    colour : ndarray, shape ``(n, 3)``
        ``N_i / s``.

    Examples
    --------
    Two photometric lights of gains (2, 1, 1) and (2, 3, 1): M = (2, 2, 1), s = 5/3.

    >>> n, c = light_normalisers([[2, 1, 1], [2, 3, 1]], [True, True])
    >>> n[0].tolist(), c[0].tolist()
    ([2.0, 2.0, 1.0], [1.2, 1.2, 0.6])
    >>> light_normalisers([[2, 1, 1], [2, 3, 1]], [True, True], "per-light")[1].round(12).tolist()
    [[1.2, 0.6, 0.6], [1.2, 1.8, 0.6]]
    """
    g = np.asarray(mean_gains, np.float64)
    ph = np.asarray(photometric, bool)
    if g.ndim != 2 or g.shape[1] != 3 or ph.shape != g.shape[:1]:
        raise ValueError(f"mean_gains: expected (n, 3) with photometric (n,), got {g.shape} and {ph.shape}")
    if not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError("mean_gains: must be finite and > 0")
    if not ph.any():
        raise ValueError("photometric: no photometric image")
    if mode not in ("common", "per-light"):
        raise ValueError(f"mode must be 'common' or 'per-light', got {mode!r}")
    m = g[ph].mean(axis=0)
    norm = np.broadcast_to(m, g.shape).copy() if mode == "common" else g.copy()
    return norm, norm / m.mean()


def saturated_codes(samples: ArrayLike, bits: int | None) -> NDArray[np.bool_] | None:
    """Pixels of an integer image with any channel at the full-scale code ``2**bits − 1``.

    Parameters
    ----------
    samples : array_like, shape ``(H, W, C)``
        Codes as stored (before decoding or any flat field).
    bits : {8, 16} or None
        None (floating-point data, which has no full-scale code) gives None.

    Returns
    -------
    ndarray of bool, shape ``(H, W)``, or None
    """
    if bits is None:
        return None
    return np.any(np.asarray(samples) == (1 << bits) - 1, axis=-1)


# ----------------------------------------------------------------- a dataset's images

#: ``read(texture, distance, elevation_deg, tilt_deg) -> ndarray or None``: how a caller reads a stored
#: image or flat field (the evaluation's context passes memoising readers).
Reader = Callable[[str, str, float, float], Any]


def light_gain(dataset: Dataset, texture: str, distance: str, elevation_deg: float, tilt_deg: float, *,
               read_flat: Reader | None = None) -> NDArray[np.float64]:
    """``G = flat / sin ε`` ``(H, W, 3)`` of an image's light (:func:`flatfield_gain`).

    ``read_flat`` (default :meth:`pbrtex.datasets.Dataset.flat_field`) reads the stored flat field.

    Raises
    ------
    DatasetError
        No flat field for that light, or one that is not > 0 everywhere.
    """
    read = read_flat or (lambda t, d, e, a: dataset.flat_field(t, d, a, e))
    flat = read(texture, distance, elevation_deg, tilt_deg)
    if flat is None:
        raise DatasetError(f"{dataset.root}: {texture}/{distance} has flat fields, but none for the "
                           f"light at tilt {tilt_deg:g}°, elevation {elevation_deg:g}°")
    sin_e = float(dataset.light(texture, distance, tilt_deg, elevation_deg)[2])
    try:
        return flatfield_gain(flat, sin_e)
    except ValueError as exc:
        raise DatasetError(f"{dataset.root}: flat field of {texture}/{distance} at tilt {tilt_deg:g}°: "
                           f"{exc}") from None


def flatfield_correction(dataset: Dataset, texture: str, distance: str, mode: str = "common", *,
                         gain: Callable[[float, float], NDArray[np.float64]] | None = None) -> Correction | None:
    """Per image ``(normaliser N, colour N/s)`` of the flat-field correction of a texture and distance
    (module docstring), None with ``mode = "none"`` or without flat fields.

    ``gain(elevation_deg, tilt_deg)`` (default :func:`light_gain`) gives an image's gain.
    """
    if mode not in FLATFIELD_MODES:
        raise ValueError(f"flatfield: expected one of {FLATFIELD_MODES}, got {mode!r}")
    if mode == "none" or not dataset.has_flat_fields(texture, distance):
        return None
    gain = gain or (lambda e, t: light_gain(dataset, texture, distance, e, t))
    ims = dataset.images(texture, distance)
    photometric = {light_key_deg(e, t) for e, t in dataset.images(texture, distance, "photometric")}
    means = [gain(e, t).mean(axis=(0, 1)) for e, t in ims]
    norms, colours = light_normalisers(means, [light_key_deg(e, t) in photometric for e, t in ims], mode)
    return {light_key_deg(e, t): (n, c) for (e, t), n, c in zip(ims, norms, colours)}


def light_colour(dataset: Dataset, texture: str, distance: str, elevation_deg: float, tilt_deg: float,
                 correction: Correction | None) -> NDArray[np.float64]:
    """``(3,)`` colour and relative strength of an image's light: after a flat-field correction the
    correction's (module docstring), else the recorded one (white if none)."""
    if correction is not None:
        return correction[light_key_deg(elevation_deg, tilt_deg)][1]
    return dataset.light_colour(texture, distance, tilt_deg, elevation_deg)


def calibrate(stored: ArrayLike, dataset: Dataset, texture: str, distance: str, elevation_deg: float,
              tilt_deg: float, *, correction: Correction | None,
              gain: Callable[[float, float], NDArray[np.float64]] | None = None,
              region: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    """The calibrated image ``(H, W, 3)`` float64 (a new array): ``stored`` corrected by the flat field
    of its light, divided by its light colour, NaN outside ``region`` (module docstring).

    Parameters
    ----------
    stored : array_like, shape (H, W, 3)
        The image as stored (linear).
    correction : dict or None
        :func:`flatfield_correction` of the texture and distance.
    gain : callable, optional
        ``gain(elevation_deg, tilt_deg)``, default :func:`light_gain` (used with a correction only).
    region : ndarray of bool, shape (H, W), optional
        The region mask (True inside); None for the whole view.
    """
    image = np.asarray(stored, np.float64)
    if correction is not None:
        g = gain(elevation_deg, tilt_deg) if gain is not None else \
            light_gain(dataset, texture, distance, elevation_deg, tilt_deg)
        image = np.asarray(apply_flatfield(image, g, correction[light_key_deg(elevation_deg, tilt_deg)][0]),
                           np.float64)
    colour = light_colour(dataset, texture, distance, elevation_deg, tilt_deg, correction)
    if np.any(colour != 1.0):
        image = image / colour
    return image if region is None else np.where(region[..., None], image, np.nan)


def saturated_pixels(dataset: Dataset, texture: str, distance: str, elevation_deg: float, tilt_deg: float,
                     stored: ArrayLike, level: float = DEFAULT_SATURATED) -> NDArray[np.bool_]:
    """``(H, W)`` pixels of an image taken as saturated: the mask recorded on import, else any channel of
    the stored values ``>= level`` (module docstring).

    Raises
    ------
    ValueError
        ``level`` is not a number (it names the config key ``config['cps']['saturated']``).
    """
    if isinstance(level, bool) or not isinstance(level, (int, float, np.floating, np.integer)) or np.isnan(level):
        raise ValueError(f"config['cps']['saturated']: expected a number, got {level!r}")
    recorded = dataset.saturation_mask(texture, distance, tilt_deg, elevation_deg)
    if recorded is not None:
        return np.asarray(recorded, bool)
    return np.any(np.asarray(stored, np.float64) >= level, axis=-1)


class PhotometricSet(NamedTuple):
    """What photometric stereo of one texture and distance is given (:func:`photometric_set`).

    Attributes
    ----------
    images : ndarray, shape (K, H, W, 3)
        The calibrated images of role ``photometric`` (float64, NaN outside the region).
    lights : ndarray, shape (K, 3)
        Their unit light vectors (measured if recorded, else from the angles).
    mask : ndarray of bool, shape (H, W), or None
        The region mask (``cps.solve(mask=...)``); None for the whole view.
    saturated : ndarray of bool, shape (K, H, W)
        The saturated pixel-images (:func:`saturated_pixels`; ``cps.solve(saturated_mask=...)``
        for the methods that take it).
    """

    images: NDArray[np.float64]
    lights: NDArray[np.float64]
    mask: NDArray[np.bool_] | None
    saturated: NDArray[np.bool_]


def photometric_set(dataset: Dataset, texture: str, distance: str, config: Mapping[str, Any] | None = None, *,
                    read_image: Reader | None = None, read_flat: Reader | None = None,
                    correction: Correction | None | str = "compute",
                    region: NDArray[np.bool_] | None | str = "read") -> PhotometricSet:
    """The photometric set of a texture and distance as the pipeline sees it: ``(images, lights, mask,
    saturated)`` (:class:`PhotometricSet`), ready for :func:`pbrtex.cps.solve`.

    Parameters
    ----------
    dataset : Dataset
    texture, distance : str
    config : mapping, optional
        An evaluation config (or the part of it used here): ``"flatfield"`` (default ``"common"``,
        :data:`FLATFIELD_MODES`) and ``config["cps"]["saturated"]`` (default
        :data:`DEFAULT_SATURATED`), the level of :func:`saturated_pixels`.
    read_image, read_flat : callable, optional
        ``read(texture, distance, elevation_deg, tilt_deg)``: how to read a stored image or flat field
        (default: from the dataset; the evaluation passes memoising readers).
    correction : dict, None or "compute"
        :func:`flatfield_correction` if already computed (default: computed here).
    region : ndarray, None or "read"
        The region mask if already read (default: :meth:`~pbrtex.datasets.Dataset.region_mask`).

    Raises
    ------
    DatasetError
        Fewer than 3 photometric images, or a flat field missing.
    """
    cfg = config or {}
    ph = dataset.images(texture, distance, "photometric")
    if len(ph) < 3:
        raise DatasetError(f"{texture}/{distance}: {len(ph)} photometric image(s), need >= 3")
    read = read_image or (lambda t, d, e, a: dataset.image(t, d, a, e))
    flat_gain = (lambda e, t: light_gain(dataset, texture, distance, e, t, read_flat=read_flat))
    if isinstance(correction, str):
        correction = flatfield_correction(dataset, texture, distance, cfg.get("flatfield", "common"), gain=flat_gain)
    if isinstance(region, str):
        region = dataset.region_mask(texture, distance)
    raw = np.stack([np.asarray(read(texture, distance, e, t), np.float64) for e, t in ph])
    imgs = np.stack([calibrate(im, dataset, texture, distance, e, t, correction=correction, gain=flat_gain,
                               region=region) for (e, t), im in zip(ph, raw)])
    lights = np.stack([dataset.light(texture, distance, t, e) for e, t in ph])
    level = (cfg.get("cps") or {}).get("saturated", DEFAULT_SATURATED)
    sat = np.stack([saturated_pixels(dataset, texture, distance, e, t, im, level) for (e, t), im in zip(ph, raw)])
    return PhotometricSet(imgs, lights, region, sat)
