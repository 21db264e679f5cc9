"""The capture-effect protocol: what the hooks of a registered effect receive (docs/DESIGN.md §3, §15).

A capture effect is a :class:`pbrtex.registry.CaptureEffect` registered by its own module (the
built-in ones are modules of :mod:`pbrtex.plugins`, each registering itself exactly as a plug-in
does).  A rig switches it on with its table ``[name]``; :func:`pbrtex.rig.load_rig` validates the
table with the effect's ``validate`` and keeps the result in ``Rig.capture_effects``; a render
job (:mod:`pbrtex.renderjobs`) calls the effect's hooks with the contexts defined here:

:class:`EffectJob`
    one (texture, distance) of the rig: its view and its render settings (after every effect's
    ``scene`` hook);
:class:`ImageCapture`
    one rendered image: its light, seed, the loaded scene, the rendered radiance, a per-job cache
    and ``finish`` (the image hooks of every active effect, for a flat field);
:class:`TruthCapture`
    the ground truth of one light: the render's truth maps (:meth:`pbrtex.render.LoadedScene.truth`);
:class:`Product`
    a file an effect renders with each image (a share map, a flat field).

Nothing here imports Mitsuba; the scene in an :class:`ImageCapture` is a loaded
:class:`pbrtex.render.LoadedScene`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from .geometry import RenderSettings, View
from .registry import CAPTURE_EFFECTS, CaptureEffect

__all__ = ["FOLDERS", "Product", "EffectJob", "ImageCapture", "TruthCapture", "active_effects",
           "light_strength"]

#: Where a :class:`Product` goes: ``truth`` (``truth/<name>_eEEE_tTTT.exr``, a per-light truth map of
#: kind ``truth``) or ``flat`` (``flat/eEEE_tTTT.exr``, a flat field: a record of kind ``flat``).
FOLDERS = ("truth", "flat")


@dataclass(frozen=True)
class Product:
    """A file an effect renders with each image (docs/DESIGN.md §3 layout).

    Attributes
    ----------
    name : str
        Its name: the truth map's stem (``truth/<name>_eEEE_tTTT.exr``); for a flat field the
        record's ``method`` is looked up under it.
    folder : {"truth", "flat"}
        :data:`FOLDERS`.
    channels : tuple of str
        The EXR's channels.
    seed : str or None
        None: rendered with the image's own seed (the same samples); a purpose string: with
        ``stable_seed(rig seed, distance, elevation, tilt, purpose)``, the same for every texture.
    record : mapping
        Further fields of its manifest record.
    """

    name: str
    folder: str = "truth"
    channels: tuple[str, ...] = ("Y",)
    seed: str | None = None
    record: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.folder not in FOLDERS:
            raise ValueError(f"product {self.name!r}: folder must be one of {list(FOLDERS)}, got {self.folder!r}")


@dataclass(frozen=True)
class EffectJob:
    """One (texture, distance) of a rig, as the effects' hooks see it.

    Attributes
    ----------
    rig : pbrtex.rig.Rig
    texture, distance : str
        Texture id, distance label.
    view : pbrtex.geometry.View
        The camera of the distance.
    settings : pbrtex.geometry.RenderSettings
        The render settings of the texture (every effect's ``scene`` hook applied).
    variant : str
        The Mitsuba variant of the job (for a scene an effect loads itself).
    """

    rig: Any
    texture: str
    distance: str
    view: View
    settings: RenderSettings
    variant: str = "auto"

    def effect(self, name: str) -> Any:
        """The settings of an active effect of the rig (None when it is off)."""
        return self.rig.capture_effects.get(name)


@dataclass
class ImageCapture:
    """One rendered image, as the ``image`` and ``render_product`` hooks see it.

    Attributes
    ----------
    job : EffectJob
    tilt_deg : float
    light : ndarray, shape (3,)
        The unit light vector.
    strength : (r, g, b) or None
        The light's strength factors (:func:`light_strength`; None: 1).
    seed : int
        The image's Mitsuba seed.
    scene : pbrtex.render.LoadedScene
        The job's scene, lit by this light.
    radiance : ndarray, shape (H, W, 3), float32
        The rendered image (linear radiance, before any ``image`` hook).
    cache : dict
        Per job, for an effect's own objects (keyed by its name: e.g. the flat-field scene).
    finish : callable
        ``finish(radiance, kind) -> radiance``: the ``image`` hooks of every active effect, in order,
        for ``kind`` (``"flat"`` for a flat field), with this capture's other fields.
    kind : {"image", "flat"}
        What ``image`` hooks are applied to.
    rng : numpy.random.Generator or None
        The image's noise generator (``kind == "image"``; seeded per image).
    product_seed : int
        The seed of the product being rendered (:attr:`Product.seed`).
    """

    job: EffectJob
    tilt_deg: float
    light: NDArray[np.float64]
    strength: tuple[float, float, float] | None
    seed: int
    scene: Any
    radiance: NDArray[np.float32]
    cache: dict[str, Any]
    finish: Callable[[NDArray[Any], str], NDArray[Any]]
    kind: str = "image"
    rng: np.random.Generator | None = None
    product_seed: int = 0


@dataclass(frozen=True)
class TruthCapture:
    """The ground truth of one light, as the ``truth`` hooks see it.

    Attributes
    ----------
    job : EffectJob
    tilt_deg : float
    light : ndarray, shape (3,)
        The unit light vector.
    maps : dict
        :meth:`pbrtex.render.LoadedScene.truth` of the job (``height`` (H, W), ...).
    """

    job: EffectJob
    tilt_deg: float
    light: NDArray[np.float64]
    maps: Mapping[str, Any]


def active_effects(rig: Any) -> list[tuple[CaptureEffect, Any]]:
    """The rig's active effects with their settings, in registration order."""
    on = rig.capture_effects
    return [(entry, on[name]) for name, entry in CAPTURE_EFFECTS.items() if name in on]


def light_strength(rig: Any, tilt_deg: float) -> tuple[float, float, float] | None:
    """The product of the active effects' ``light`` factors for an image (None: no effect changes it)."""
    out: NDArray[np.float64] | None = None
    for entry, settings in active_effects(rig):
        if entry.light is None:
            continue
        f = entry.light(settings, float(tilt_deg))
        if f is None:
            continue
        f = np.asarray(f, np.float64).reshape(3)
        out = f if out is None else out * f
    return None if out is None else (float(out[0]), float(out[1]), float(out[2]))
