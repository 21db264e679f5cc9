"""Where the finite lamps really are: three rig asymmetries of one model (the tilt study's (a);
docs/EFFECTS.md).

``[lamps]`` places the lamp of light vector ``L`` at ``centre + R·L`` (a spot aimed at the centre):
every lamp on one circle round the sample, at one distance, aimed at the sample.  A real rig is off
that in three ways, each a capture effect of its own table here; they share one model, the lamp's
true position and aim (:class:`pbrtex.geometry.Lamp`'s ``axis_offset``, ``distances`` and ``aims``,
which :mod:`pbrtex.render` renders and :func:`pbrtex.geometry.lamp_field` integrates in closed form),
so one module holds them and they combine:

``[lamp_offset]`` ``dx``, ``dy``
    The centre of the lamps' circle is at ``(dx, dy)`` world units from the view centre (the sample
    sits off the rig's axis by ``(−dx, −dy)``): the lamp of ``L`` is at ``centre + (dx, dy, 0) + R·L``,
    and a spot aims at the circle's centre (where the rig expects the sample).  Irradiance and light
    direction at the sample then change with the lamp's position: ``1 − 3 (s·L)/R`` to first order.
``[lamp_distance]`` ``spread = ε`` (0 <= ε < 1), ``phase_deg = τ0``, or ``distances = { "90" = 5.2, ... }``
    The lamp at tilt τ is at ``R_τ = R (1 + ε cos(τ − τ0))`` from the circle's centre, or at the listed
    distance (world units, > 0; tilts not listed keep ``R``).  The lamp's intensity stays ``E·R²``,
    so the irradiance at the sample is ``E (R/R_τ)²``.
``[lamp_aim]`` ``angle_deg = α``, ``direction_deg = ψ``, or ``angles_deg = { "0" = 3.0, ... }``
    Spots only: each spot's axis is turned by α (every lamp, or the listed ones; 0 <= α < the
    cutoff) from the line to the circle's centre, toward the world azimuth ψ (the same for every
    lamp: the beams' centres all move toward ψ), so the beam's falloff crosses the field.

Truth (exact): each image's record carries ``lamp_position`` (where the lamp really was; without these
effects ``[lamps]`` records the nominal one), and ``lamp_axis_offset`` / ``lamp_distance`` (R_τ) /
``lamp_aim_deg`` ([α, ψ]) and, for a spot, ``lamp_aim_point`` (where its axis meets ``z = 0``);
``truth/light_*`` holds the true per-pixel direction and irradiance, and ``flat/*``
(``[lamps].flat_fields``) the white target under the true lamp, so the flat-field correction
(``pbrtex evaluate`` ``flatfield = "common"``) divides the irradiance pattern out while the direction
error stays.  The evaluation is not told otherwise: photometric stereo and the
relit predictions use the nominal light vectors.

Needs ``[lamps]`` with ``kind = "point"`` or ``"spot"`` (``"spot"`` for ``[lamp_aim]``); that, and that
a spot still lights the whole farthest view, is checked when the rig's render settings are made
(:meth:`pbrtex.rig.Rig.render_settings`, before any render), with a :class:`pbrtex.rig.RigError`
naming the table.  A rig without these tables renders what it rendered before, file for file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from pbrtex.geometry import Lamp, RenderSettings
from pbrtex.metrics import angular_error
from pbrtex.registry import register_effect
from pbrtex.rig import RigError, cosine_law, tilt_entry

__all__ = ["RigFrame", "LampOffset", "LampDistance", "LampAim", "beam_corner_angle_deg"]


@dataclass(frozen=True)
class RigFrame:
    """What an effect's ``validate`` saw of the rig, for the checks made once the lamps are known.

    Attributes
    ----------
    tilts_deg : tuple of float
        The rig's unique light tilts (degrees in [0, 360)).
    lights : tuple of (float, float, float)
        Their unit light vectors.
    half_view : (float, float)
        Half the width and height (world units on ``z = 0``) of the farthest view.
    far : str
        Its distance label.
    """

    tilts_deg: tuple[float, ...]
    lights: tuple[tuple[float, float, float], ...]
    half_view: tuple[float, float]
    far: str

    @classmethod
    def of(cls, rig: Any) -> "RigFrame":
        """The frame of a rig (:class:`pbrtex.rig.Rig`)."""
        tilts = tuple(float(t) for t, _ in rig.lights())
        far = rig.labels[-1]
        vh, vw = rig.view_size(far)
        return cls(tilts, tuple(tuple(float(v) for v in rig.light_vector(t)) for t in tilts), (vw / 2, vh / 2), far)


def beam_corner_angle_deg(lamp: Lamp, light: Any, half_view: tuple[float, float]) -> float:
    """Largest angle (degrees) between a spot's axis and the rays to the corners of a view centred at
    the origin (half sizes ``half_view``), for the lamp of light vector ``light`` where it really is."""
    pos = lamp.position(light)
    axis = lamp.aim_target(light) - pos
    axis /= np.linalg.norm(axis)
    hw, hh = half_view
    d = np.array([[sx * hw, sy * hh, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) - pos
    return float(np.degrees(angular_error(d, np.broadcast_to(axis, d.shape))).max())


def _finite_lamp(st: RenderSettings, table: str, spot: bool = False) -> Lamp:
    lamp = st.lamp
    need = ("spot",) if spot else ("point", "spot")
    if lamp is None or lamp.kind not in need:
        kinds = " or ".join(f'"{k}"' for k in need)
        raise RigError(f"rig: [{table}]: needs {'spot' if spot else 'finite'} lamps: set [lamps] kind = {kinds} "
                       f"(got {'directional' if lamp is None else repr(lamp.kind)})")
    return lamp


def _check_beam(lamp: Lamp, frame: RigFrame, table: str) -> None:
    if lamp.kind != "spot":
        return
    cut = math.degrees(float(lamp.cutoff))
    for tilt, light in zip(frame.tilts_deg, frame.lights):
        if (lamp.aim_target(light) - lamp.position(light))[2] >= 0:
            raise RigError(f"rig: [{table}]: the spot at tilt {tilt:g} is aimed above the horizon")
        ang = beam_corner_angle_deg(lamp, light, frame.half_view)
        if ang >= cut:
            raise RigError(f"rig: [{table}]: the spot at tilt {tilt:g} no longer lights the whole view at {frame.far} "
                           f"(a corner is {ang:.3g} deg off its axis, cutoff {cut:g} deg)")


def _position_record(job: Any, light: Any) -> dict[str, Any]:
    lamp = job.settings.lamp
    c3 = (float(job.view.centre[0]), float(job.view.centre[1]), 0.0)
    out: dict[str, Any] = {"lamp_position": [float(v) for v in lamp.position(light, c3)]}
    if lamp.kind == "spot":   # where the spot's axis meets z = 0
        pos = np.asarray(out["lamp_position"])
        axis = lamp.aim_target(light, c3) - pos
        out["lamp_aim_point"] = [float(v) for v in pos - (pos[2] / axis[2]) * axis]
    return out


def _note(what: str) -> Any:
    def note(name: str, s: Any, job: Any) -> str:
        return (f"; for the nominal lamp: the lamp is really {what} (the image record's lamp_position)"
                if name in ("lit", "rho_normal") else "")
    return note


# ----------------------------------------------------------------- [lamp_offset]
@dataclass(frozen=True)
class LampOffset:
    """The lamps' circle centred at ``(dx, dy)`` world units from the view centre."""

    dx: float = 0.0
    dy: float = 0.0
    frame: RigFrame | None = field(default=None, compare=False, repr=False)

    def lamp(self, lamp: Lamp) -> Lamp:
        """``lamp`` on the offset circle."""
        return replace(lamp, axis_offset=(self.dx, self.dy))


def _offset_validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampOffset:
    return LampOffset(ck.number("lamp_offset.dx", t.get("dx", 0.0)), ck.number("lamp_offset.dy", t.get("dy", 0.0)),
                      RigFrame.of(rig))


def _offset_scene(st: RenderSettings, s: LampOffset, texture: Any) -> RenderSettings:
    lamp = s.lamp(_finite_lamp(st, "lamp_offset"))
    _check_beam(lamp, s.frame, "lamp_offset")
    return replace(st, lamp=lamp)


register_effect(
    name="lamp_offset",
    options={"dx": 0.0, "dy": 0.0},
    validate=_offset_validate,
    describe=lambda s: f"lamps' circle centred at ({s.dx:g}, {s.dy:g}) from the view centre (records' lamp_position)",
    summary=lambda s, rig, textures: {} if s is None else {"lamp_axis_offset": [s.dx, s.dy]},
    config=lambda s: {"dx": s.dx, "dy": s.dy},
    scene=_offset_scene,
    note=_note("on a circle off the sample's axis"),
    record=lambda s, job, tilt_deg, light: {"lamp_axis_offset": [s.dx, s.dy], **_position_record(job, light)},
)


# ----------------------------------------------------------------- [lamp_distance]
@dataclass(frozen=True)
class LampDistance:
    """The lamp's distance per position: ``R (1 + spread·cos(tilt − phase))``, or ``distances[tilt]``."""

    spread: float = 0.0
    phase_deg: float = 0.0
    distances: dict[str, float] = field(default_factory=dict)
    frame: RigFrame | None = field(default=None, compare=False, repr=False)

    def distance(self, tilt_deg: float, nominal: float) -> float:
        """``R_τ`` of the lamp at ``tilt_deg`` given the nominal distance ``R`` (> 0)."""
        if self.distances:
            return float(tilt_entry(self.distances, tilt_deg, nominal))
        return nominal * cosine_law(tilt_deg, self.spread, self.phase_deg)

    def lamp(self, lamp: Lamp) -> Lamp:
        """``lamp`` with a distance per position of the rig."""
        r0 = float(lamp.distance)
        return replace(lamp, distances=tuple((math.radians(t), self.distance(t, r0)) for t in self.frame.tilts_deg
                                             if self.distance(t, r0) != r0))


def _distance_validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampDistance:
    spread, phase, table = ck.law_or_table("lamp_distance", t, rig, "distances",
                                           lambda key, r: ck.number(key, r, lo=0.0, lo_open=True))
    return LampDistance(spread, phase, table, RigFrame.of(rig))


def _distance_scene(st: RenderSettings, s: LampDistance, texture: Any) -> RenderSettings:
    lamp = s.lamp(_finite_lamp(st, "lamp_distance"))
    _check_beam(lamp, s.frame, "lamp_distance")
    return replace(st, lamp=lamp)


def _distance_summary(s: LampDistance | None, rig: Any, textures: Any) -> dict[str, Any]:
    if s is None or rig.lamps is None or rig.lamps.distance is None:
        return {}
    return {"lamp_distance": {f"{t:g}": s.distance(t, float(rig.lamps.distance)) for t, _ in rig.lights()}}


def _distance_record(s: LampDistance, job: Any, tilt_deg: float, light: Any) -> dict[str, Any]:
    return {"lamp_distance": s.distance(tilt_deg, float(job.settings.lamp.distance)), **_position_record(job, light)}


register_effect(
    name="lamp_distance",
    options={"spread": 0.0, "phase_deg": 0.0, "distances": {}},
    validate=_distance_validate,
    describe=lambda s: "lamp distance per position (" + (f"distances per tilt {s.distances}" if s.distances else
                                                         f"R (1 + {s.spread:g} cos(tilt - {s.phase_deg:g} deg))")
    + "; the image records' lamp_distance)",
    summary=_distance_summary,
    config=lambda s: {"spread": s.spread, "phase_deg": s.phase_deg, "distances": dict(s.distances)},
    scene=_distance_scene,
    note=_note("at its own distance"),
    record=_distance_record,
)


# ----------------------------------------------------------------- [lamp_aim]
@dataclass(frozen=True)
class LampAim:
    """Spots aimed off the circle's centre: by ``angle_deg`` (or ``angles_deg[tilt]``) toward ``direction_deg``."""

    angle_deg: float = 0.0
    direction_deg: float = 0.0
    angles_deg: dict[str, float] = field(default_factory=dict)
    frame: RigFrame | None = field(default=None, compare=False, repr=False)

    def angle(self, tilt_deg: float) -> float:
        """The aim error α (degrees) of the spot at ``tilt_deg``."""
        if self.angles_deg:
            return float(tilt_entry(self.angles_deg, tilt_deg, 0.0))
        return self.angle_deg

    def lamp(self, lamp: Lamp) -> Lamp:
        """``lamp`` with every position's aim."""
        psi = math.radians(self.direction_deg)
        return replace(lamp, aims=tuple((math.radians(t), math.radians(self.angle(t)), psi)
                                        for t in self.frame.tilts_deg if self.angle(t) != 0.0))


def _aim_validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampAim:
    angle = ck.number("lamp_aim.angle_deg", t.get("angle_deg", 0.0), lo=0.0, hi=90.0, hi_open=True)
    psi = ck.number("lamp_aim.direction_deg", t.get("direction_deg", 0.0))
    table = {k: ck.number(f"lamp_aim.angles_deg.{k}", a, lo=0.0, hi=90.0, hi_open=True)
             for k, a in ck.tilt_table("lamp_aim.angles_deg", t.get("angles_deg", {}), rig).items()}
    if table and "angle_deg" in t:
        raise ck.fail("lamp_aim.angles_deg", "give either angles_deg or angle_deg, not both")
    return LampAim(angle, psi, table, RigFrame.of(rig))


def _aim_scene(st: RenderSettings, s: LampAim, texture: Any) -> RenderSettings:
    lamp = _finite_lamp(st, "lamp_aim", spot=True)
    cut = math.degrees(float(lamp.cutoff))
    for tilt in s.frame.tilts_deg:
        if s.angle(tilt) >= cut:
            key = "angles_deg" if s.angles_deg else "angle_deg"
            raise RigError(f"rig: [lamp_aim]: {key}: the spot at tilt {tilt:g} is aimed {s.angle(tilt):g} deg off, "
                           f"not less than its cutoff {cut:g} deg (the sample is out of its beam)")
    lamp = s.lamp(lamp)
    _check_beam(lamp, s.frame, "lamp_aim")
    return replace(st, lamp=lamp)


register_effect(
    name="lamp_aim",
    options={"angle_deg": 0.0, "direction_deg": 0.0, "angles_deg": {}},
    validate=_aim_validate,
    describe=lambda s: ("spots aimed off the centre (" + (f"angles per tilt {s.angles_deg}" if s.angles_deg else
                                                          f"{s.angle_deg:g} deg")
                        + f" toward azimuth {s.direction_deg:g} deg; the image records' lamp_aim_deg)"),
    summary=lambda s, rig, textures: {} if s is None else
    {"lamp_aim_deg": {f"{t:g}": [s.angle(t), s.direction_deg] for t, _ in rig.lights()}},
    config=lambda s: {"angle_deg": s.angle_deg, "direction_deg": s.direction_deg, "angles_deg": dict(s.angles_deg)},
    scene=_aim_scene,
    note=_note("aimed off the sample"),
    record=lambda s, job, tilt_deg, light: {"lamp_aim_deg": [s.angle(tilt_deg), s.direction_deg],
                                            **_position_record(job, light)},
)
