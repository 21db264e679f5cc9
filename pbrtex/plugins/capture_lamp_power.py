"""The ``[lamp_power]`` capture effect: the relative power of the lamp at each of its positions
(the tilt study's unequal lamps; docs/EFFECTS.md).

A real rig moves one lamp around the sample, or uses several lamps, and the power reaching the sample
is not quite the same from every position.  This effect scales the light of each image by a gain ``g``
(its irradiance, or a finite lamp's intensity, times ``g``; a flat field rendered under the same lamp
scales with it), and records it as the image's truth: its manifest record carries ``lamp_power`` = g
(exact), and the manifest's ``effects.lamp_power`` maps every tilt to its gain.  The rest of the
pipeline is not told (``light_colour`` is what ``pbrtex evaluate`` divides out; this is not it):
photometric stereo sees the error of unequal lamps.

Rig table, one of

``spread = ε`` (0 <= ε < 1) and ``phase_deg = τ0`` (default 0)
    ``g(τ) = 1 + ε cos(τ − τ0)``: the lamp brightest at tilt τ0, ``1 ± ε`` at most;
``gains = { "0" = 1.02, "90" = 0.97, ... }``
    an explicit table tilt (degrees, a light of the rig) -> gain (> 0); tilts not listed keep 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from pbrtex.registry import register_effect
from pbrtex.rig import cosine_law, tilt_entry

__all__ = ["LampPower"]


@dataclass(frozen=True)
class LampPower:
    """Relative lamp power per position: ``1 + spread·cos(tilt − phase)``, or ``gains[tilt]`` (1 if absent)."""

    spread: float = 0.0
    phase_deg: float = 0.0
    gains: dict[str, float] = field(default_factory=dict)

    def gain(self, tilt_deg: float) -> float:
        """The gain of the lamp at ``tilt_deg`` (> 0)."""
        if self.gains:
            return float(tilt_entry(self.gains, tilt_deg, 1.0))
        return cosine_law(tilt_deg, self.spread, self.phase_deg)


def _validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampPower:
    spread, phase, gains = ck.law_or_table("lamp_power", t, rig, "gains",
                                           lambda key, g: ck.number(key, g, lo=0.0, lo_open=True))
    return LampPower(spread, phase, gains)


def _describe(s: LampPower) -> str:
    law = (f"gains per tilt {s.gains}" if s.gains else
           f"gain 1 + {s.spread:g} cos(tilt - {s.phase_deg:g} deg)")
    return f"lamp power ({law}; the image records' lamp_power)"


def _note(name: str, s: LampPower, job: Any) -> str:
    return ("; for the nominal lamp power: each image's light is scaled by its gain (the image record's "
            "lamp_power)" if name == "rho_normal" else "")


register_effect(
    name="lamp_power",
    options={"spread": 0.0, "phase_deg": 0.0, "gains": {}},
    validate=_validate,
    describe=_describe,
    summary=lambda s, rig, textures: {} if s is None else
    {"lamp_power": {f"{t:g}": s.gain(t) for t, _ in rig.lights()}},
    config=lambda s: {"spread": s.spread, "phase_deg": s.phase_deg, "gains": dict(s.gains)},
    light=lambda s, tilt_deg: (s.gain(tilt_deg),) * 3,
    note=_note,
    record=lambda s, job, tilt_deg, light: {"lamp_power": s.gain(tilt_deg)},
)
