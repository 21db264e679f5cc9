"""The ``[sensor]`` capture effect: a camera sensor applied to every rendered image (docs/DESIGN.md §3;
the model is :mod:`pbrtex.sensor`).

Rig table (every key optional; :class:`pbrtex.sensor.SensorModel`): ``exposure``, ``gain``,
``read_noise``, ``bits``, ``gamma``, ``vignetting`` (``"cos4"`` may omit ``vignetting_corner``: the
natural vignetting of the perspective camera), ``vignetting_corner``, ``gain_rgb``.  An image is
recorded through the whole model with its own seeded generator; a flat field (another effect's
product) carries only the vignetting (a flat field is the mean of many captures).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pbrtex import colourspace, sensor
from pbrtex.registry import register_effect
from pbrtex.sensor import SensorModel

__all__ = ["validate", "flat_field", "describe"]


def validate(table: Mapping[str, Any], rig: Any, ck: Any) -> SensorModel:
    """The checked :class:`~pbrtex.sensor.SensorModel` of a ``[sensor]`` table (RigError naming the key)."""
    s = {**asdict(SensorModel()), **table}
    exposure = ck.number("sensor.exposure", s["exposure"], lo=0.0, lo_open=True)
    gain = s["gain"]
    if gain is not None:
        gain = ck.number("sensor.gain", gain, lo=0.0, lo_open=True)
    read_noise = ck.number("sensor.read_noise", s["read_noise"], lo=0.0)
    bits = s["bits"]
    if bits is not None:
        bits = ck.integer("sensor.bits", bits, lo=1)
        if bits > 32:
            raise ck.fail("sensor.bits", f"must be <= 32, got {bits}")
    try:
        gamma = colourspace.parse_gamma(s["gamma"], "gamma")
    except ValueError as exc:
        raise ck.fail("sensor.gamma", str(exc).removeprefix("gamma: ")) from None
    if not isinstance(s["gamma"], str):
        gamma = float(s["gamma"])  # a number stays a number (1.0 is recorded as 1.0, not "linear")
    law = s["vignetting"]
    if law is False or (isinstance(law, str) and law.strip().lower() == "none"):
        law = None
    corner = s["vignetting_corner"]
    if law is None:
        if corner is not None:
            raise ck.fail("sensor.vignetting_corner", "given without sensor.vignetting (set vignetting = "
                                                      f"{' or '.join(repr(k) for k in sensor.VIGNETTING)})")
    else:
        law = ck.choice("sensor.vignetting", law, tuple(sensor.VIGNETTING))
        if corner is None:
            if law != "cos4" or rig.camera != "perspective":
                raise ck.fail("sensor.vignetting_corner", "required (the relative illumination at the image "
                                                          "corners, in (0, 1]); only \"cos4\" with the perspective "
                                                          "camera derives it from fov_deg")
            corner = sensor.cos4_corner(rig.image_size, rig.fov_deg)
        else:
            corner = ck.number("sensor.vignetting_corner", corner, lo=0.0, hi=1.0, lo_open=True)
    g = s["gain_rgb"]
    if not isinstance(g, (list, tuple)) or len(g) != 3:
        raise ck.fail("sensor.gain_rgb", f"expected three relative channel sensitivities [r, g, b], got {g!r}")
    gain_rgb = tuple(ck.number(f"sensor.gain_rgb[{i}]", x, lo=0.0, hi=1.0, lo_open=True) for i, x in enumerate(g))
    return SensorModel(exposure=exposure, gain=gain, read_noise=read_noise, bits=bits, gamma=gamma,
                       vignetting=law, vignetting_corner=corner, gain_rgb=gain_rgb)


def flat_field(radiance: ArrayLike, model: SensorModel | None = None) -> NDArray[np.float32]:
    """A rendered flat field as recorded: times the sensor's vignetting gain (if any), float32 ``(H, W, 3)``.

    The sensor's noise and quantisation are left out: a flat field is the mean of many captures
    (docs/IMPORT.md).
    """
    img = np.asarray(radiance, np.float64)
    if model is not None and model.vignetting is not None:
        img = img * sensor.vignetting_gain(img.shape[:2], model.vignetting, float(model.vignetting_corner))[..., None]
    return img.astype(np.float32)


def _image(radiance: NDArray[Any], model: SensorModel, capture: Any) -> NDArray[np.float32]:
    if capture.kind == "flat":
        return flat_field(radiance, model)
    return sensor.apply_model(radiance, model, capture.rng)


def describe(model: SensorModel) -> str:
    """The manifest's method text of the sensor."""
    parts = [f"exposure {model.exposure:g}"]
    if model.gain is not None:
        parts.append(f"shot noise at {model.gain:g} e- full scale")
    if model.read_noise:
        parts.append(f"read noise {model.read_noise:g} e-")
    if model.bits is not None:
        parts.append(f"{model.bits}-bit {model.gamma}")
    if model.vignetting is not None:
        parts.append(f"{model.vignetting} vignetting (corner {model.vignetting_corner:.3g})")
    if tuple(model.gain_rgb) != (1.0, 1.0, 1.0):
        parts.append(f"raw sensitivities {list(model.gain_rgb)}")
    return "sensor (" + ", ".join(parts) + "; pbrtex.sensor, seeded per image)"


register_effect(
    name="sensor",
    options=asdict(SensorModel()),
    validate=validate,
    describe=describe,
    summary=lambda model, rig, textures: {"sensor": model is not None},
    config=asdict,
    image=_image,
)
