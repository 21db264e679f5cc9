"""The ``[lamps]`` capture effect: the rig's light sources — lamps at a finite distance, light colours
and flat fields (docs/DESIGN.md §2, §3; docs/EFFECTS.md).

Rig table: ``kind`` (``"directional"``, default, ``"point"`` or ``"spot"``), ``distance`` (world units
from the view centre along each light vector; point and spot), ``cutoff_deg`` and ``beam_width_deg``
(spot half-angles; the beam defaults to ¾ of the cutoff), ``colour`` (linear factors of every lamp),
``colours`` (per-tilt colours, keyed by the tilt in degrees), ``flat_fields`` (render a flat white
target under every lamp at every distance, ``flat/eEEE_tTTT.exr``; default true for finite lamps).

A finite lamp writes per light ``truth/light_eEEE_tTTT.exr``: the unit vector to the lamp and the
irradiance across its beam at each pixel (:func:`pbrtex.geometry.lamp_field`, closed form); its image
records carry ``lamp_position``, and coloured ones ``light_colour`` (which ``pbrtex evaluate`` divides
out).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from pbrtex import render
from pbrtex.capture import Product
from pbrtex.conventions import lamp_position
from pbrtex.metrics import angular_error
from pbrtex.geometry import LAMP_KINDS, Lamp, RenderSettings, lamp_field
from pbrtex.registry import register_effect
from pbrtex.rig import tilt_entry

__all__ = ["LampModel", "FLAT_METHOD"]


@dataclass(frozen=True)
class LampModel:
    """The rig's light sources (the ``[lamps]`` table).

    Attributes
    ----------
    kind : {"directional", "point", "spot"}
        See :class:`pbrtex.geometry.Lamp`.
    distance : float or None
        ``R``: world units from the view centre along each light vector (point and spot lamps).
    cutoff_deg, beam_width_deg : float or None
        Spot half-angles (``beam_width_deg`` defaults to ¾ of ``cutoff_deg``).
    colour : (float, float, float) or None
        Linear colour factors of every lamp (each > 0; channel mean 1 keeps the nominal strength);
        None: white.
    colours : dict of str -> (float, float, float)
        Per-tilt colours overriding ``colour``, keyed by the tilt in degrees as written by ``f"{tilt:g}"``.
    flat_fields : bool
        Render a flat white target under every lamp at every distance (``flat/e055_tTTT.exr``).
    """

    kind: str = "directional"
    distance: float | None = None
    cutoff_deg: float | None = None
    beam_width_deg: float | None = None
    colour: tuple[float, float, float] | None = None
    colours: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    flat_fields: bool = False

    @property
    def finite(self) -> bool:
        """Whether the lamps are at a finite distance (point or spot)."""
        return self.kind != "directional"

    def lamp(self) -> Lamp:
        """The lamp as :mod:`pbrtex.render` takes it (radians inside)."""
        rad = (lambda v: None if v is None else math.radians(v))
        return Lamp(self.kind, self.distance, rad(self.cutoff_deg), rad(self.beam_width_deg))

    def colour_at(self, tilt_deg: float) -> tuple[float, float, float] | None:
        """Colour of the lamp at a tilt (None: white)."""
        return tilt_entry(self.colours, tilt_deg, self.colour)


#: How a flat field is made (its manifest record's ``method``).
FLAT_METHOD = ("flat matte (Lambertian) target of albedo 1 on z = 0 under the image's lamp, same camera and spp, "
               "direct integrator, seeded per light and distance (the same for every texture); times the sensor's "
               "vignetting if it has one (what an averaged capture of a white target records); no noise, no "
               "quantisation")

#: The ``light`` truth map's method.
LIGHT_METHOD = ("closed form: X, Y, Z the unit vector to the lamp from the point where the pixel's centre ray meets "
                "z = the footprint-mean height (truth/height.exr), E the irradiance across the beam there "
                "(E*R^2/r^2, times the spot falloff)")


def validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampModel:
    """The checked :class:`LampModel` of a ``[lamps]`` table (RigError naming the key)."""
    kind = ck.choice("lamps.kind", t.get("kind", "directional"), LAMP_KINDS)
    dist = cut = beam = None
    if kind == "directional":
        for k in ("distance", "cutoff_deg", "beam_width_deg"):
            if t.get(k) is not None:
                raise ck.fail(f"lamps.{k}", "given for kind 'directional' (set kind = \"point\" or \"spot\")")
    else:
        if t.get("distance") is None:
            raise ck.fail("lamps.distance", f"required for kind {kind!r} (world units from the view centre)")
        dist = ck.number("lamps.distance", t["distance"], lo=0.0, lo_open=True)
    if kind == "spot":
        if t.get("cutoff_deg") is None:
            raise ck.fail("lamps.cutoff_deg", "required for kind 'spot' (half-angle of the beam)")
        cut = ck.number("lamps.cutoff_deg", t["cutoff_deg"], lo=0.0, hi=90.0, lo_open=True)
        beam = ck.number("lamps.beam_width_deg", t.get("beam_width_deg", 0.75 * cut), lo=0.0, hi=cut,
                         lo_open=True, hi_open=True)
    elif kind == "point" and (t.get("cutoff_deg") is not None or t.get("beam_width_deg") is not None):
        raise ck.fail("lamps.cutoff_deg", "given for kind 'point' (set kind = \"spot\")")
    colour = None if t.get("colour") is None else ck.rgb("lamps.colour", t["colour"])
    colours = {k: ck.rgb(f"lamps.colours.{k}", c) for k, c in ck.tilt_table("lamps.colours", t.get("colours", {}),
                                                                             rig).items()}
    flat = ck.boolean("lamps.flat_fields", t.get("flat_fields", kind != "directional"))
    lam = LampModel(kind=kind, distance=dist, cutoff_deg=cut, beam_width_deg=beam, colour=colour,
                    colours=colours, flat_fields=flat)
    if kind == "spot":   # a spot lights the whole farthest view
        far = rig.labels[-1]
        vh, vw = rig.view_size(far)
        corners = np.array([[sx * vw / 2, sy * vh / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
        for tilt, _ in rig.lights():
            pos = lamp_position(rig.light_vector(tilt), float(dist))
            axis = -pos / np.linalg.norm(pos)
            d = corners - pos
            ang = np.degrees(angular_error(d, np.broadcast_to(axis, d.shape))).max()
            if ang >= float(cut):
                raise ck.fail("lamps.cutoff_deg", f"the spot at tilt {tilt:g} does not light the whole view at "
                                                  f"{far} (its corner is {ang:.3g} deg off the axis)")
    return lam


def _scene(st: RenderSettings, lam: LampModel, texture: str | None) -> RenderSettings:
    return replace(st, lamp=lam.lamp()) if lam.finite else st


def _render_flat(name: str, lam: LampModel, capture: Any) -> dict[str, Any]:
    job = capture.job
    flat = capture.cache.get("lamps")
    if flat is None:
        flat = capture.cache["lamps"] = render.load_flat_scene(job.view, job.settings, variant=job.variant)
    flat.set_light(capture.light, capture.strength)
    return {"RGB": capture.finish(flat.render(capture.product_seed), "flat")}


def _light_map(name: str, lam: LampModel, capture: Any) -> dict[str, Any]:
    job = capture.job
    vec, irr = lamp_field(job.view, capture.maps["height"], capture.light, job.settings)
    return {"X": vec[..., 0], "Y": vec[..., 1], "Z": vec[..., 2], "E": irr}


def _note(name: str, lam: LampModel, job: Any) -> str:
    if not lam.finite or name not in ("lit", "rho_normal"):
        return ""
    return ("; for the lamp's nominal direction L and irradiance E at the view centre: the lamp's "
            "direction and irradiance at each pixel are in truth/light_*" +
            (" (shadows of the render fall along the per-pixel direction)" if name == "lit" else ""))


def _record(lam: LampModel, job: Any, tilt_deg: float, light: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    colour = lam.colour_at(tilt_deg)
    if colour is not None:
        out["light_colour"] = [float(c) for c in colour]
    if lam.finite:
        out["lamp_position"] = [float(v) for v in lamp_position(light, float(lam.distance))]
    return out


def _summary(lam: LampModel | None, rig: Any, textures: Any) -> dict[str, Any]:
    finite = lam is not None and lam.finite
    coloured = lam is not None and (lam.colour is not None or bool(lam.colours))
    return {
        "finite_lamps": ({"kind": lam.kind, "distance": lam.distance, "cutoff_deg": lam.cutoff_deg,
                          "beam_width_deg": lam.beam_width_deg} if finite else None),
        "light_colours": ({f"{t:g}": list(c) for t, _ in rig.lights()
                           if (c := lam.colour_at(t)) is not None} if coloured else None),
        "flat_fields": lam is not None and lam.flat_fields,
    }


def describe(lam: LampModel) -> str:
    """The manifest's method text of the lamps."""
    parts = [f"{lam.kind} lamps at distance {lam.distance:g} (truth/light_*)" if lam.finite else "directional lamps"]
    if lam.colour is not None or lam.colours:
        parts.append("light colours")
    if lam.flat_fields:
        parts.append("flat fields (flat/)")
    return ", ".join(parts)


register_effect(
    name="lamps",
    options={"kind": "directional", "distance": None, "cutoff_deg": None, "beam_width_deg": None, "colour": None,
             "colours": {}, "flat_fields": None},
    validate=validate,
    describe=describe,
    summary=_summary,
    config=asdict,
    scene=_scene,
    light=lambda lam, tilt_deg: lam.colour_at(tilt_deg),
    products=lambda lam, job: (Product("flat", "flat", ("R", "G", "B"), seed="flat", record={"albedo": 1.0}),)
    if lam.flat_fields else (),
    render_product=_render_flat,
    method=lambda name, lam, job: FLAT_METHOD if name == "flat" else LIGHT_METHOD,
    truth_maps=lambda lam, job: {"light": ("X", "Y", "Z", "E")} if lam.finite else {},
    truth=_light_map,
    note=_note,
    record=_record,
    seeds=lambda lam: ({"flat": "stable_seed(rig seed, distance, elevation_deg, tilt_deg, 'flat') -> uint32 "
                                "(the same for every texture); per-file value in files[].seed"}
                       if lam.flat_fields else {}),
)
