"""The ``[lamp_colour]`` capture effect: a colour of the lamp at each of its positions that nobody
measured (the tilt study's uncorrected per-lamp colour; docs/EFFECTS.md).

``[lamps].colour`` / ``colours`` are the rig's *known* light colours: each image's record carries
``light_colour`` and ``pbrtex evaluate`` divides it out.  This effect is the other case, lamps whose
colours differ and were not calibrated: it multiplies the light of each image by per-channel factors
``c(τ)`` (a flat field rendered under the same lamp has them too) and records them as the image's
truth, ``lamp_colour`` (exact; *not* ``light_colour``), with the manifest's ``effects.lamp_colour``
mapping every tilt to its factors.  Without a flat-field correction photometric stereo sees lamps of
different colours; with it (``pbrtex evaluate`` ``flatfield = "common"``) the flat fields divide them
out channel by channel.

Rig table, one of

``spread = ε`` (0 <= ε < 1), ``phase_deg = τ0`` (default 0), ``weights = [w_r, w_g, w_b]`` (default
``[1, 0, -1]``, each in [-1, 1])
    ``c_k(τ) = 1 + ε·w_k·cos(τ − τ0)``: with the default weights the lamp at τ0 is warmer (red up,
    blue down by ε), the one opposite cooler, and the channel mean stays 1;
``colours = { "0" = [1.05, 1.0, 0.95], ... }``
    an explicit table tilt (degrees, a light of the rig) -> linear factors (each > 0); tilts not
    listed keep white.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from pbrtex.registry import register_effect
from pbrtex.rig import cosine_law, tilt_entry

__all__ = ["LampColour"]


@dataclass(frozen=True)
class LampColour:
    """Uncorrected lamp colour per position: ``1 + spread·w·cos(tilt − phase)``, or ``colours[tilt]``
    (white if absent)."""

    spread: float = 0.0
    phase_deg: float = 0.0
    weights: tuple[float, float, float] = (1.0, 0.0, -1.0)
    colours: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def colour(self, tilt_deg: float) -> tuple[float, float, float]:
        """Linear factors ``(r, g, b)`` (each > 0) of the lamp at ``tilt_deg``."""
        if self.colours:
            return tuple(tilt_entry(self.colours, tilt_deg, (1.0, 1.0, 1.0)))  # type: ignore[return-value]
        return tuple(cosine_law(tilt_deg, self.spread * w, self.phase_deg) for w in self.weights)  # type: ignore[return-value]


def _validate(t: Mapping[str, Any], rig: Any, ck: Any) -> LampColour:
    spread, phase, colours = ck.law_or_table("lamp_colour", t, rig, "colours", ck.rgb,
                                             law_keys=("phase_deg", "weights"), law_words="with phase_deg, weights")
    w = t.get("weights", [1.0, 0.0, -1.0])
    if not isinstance(w, (list, tuple)) or len(w) != 3:
        raise ck.fail("lamp_colour.weights", f"expected three numbers [w_r, w_g, w_b], got {w!r}")
    weights = tuple(ck.number(f"lamp_colour.weights[{i}]", x, lo=-1.0, hi=1.0) for i, x in enumerate(w))
    return LampColour(spread, phase, weights, colours)  # type: ignore[arg-type]


def _describe(s: LampColour) -> str:
    law = (f"factors per tilt {s.colours}" if s.colours else
           f"factors 1 + {s.spread:g} {list(s.weights)} cos(tilt - {s.phase_deg:g} deg)")
    return f"uncorrected lamp colour ({law}; the image records' lamp_colour)"


def _note(name: str, s: LampColour, job: Any) -> str:
    return ("; for white lamps: each image's light is coloured by its lamp (the image record's lamp_colour)"
            if name == "rho_normal" else "")


register_effect(
    name="lamp_colour",
    options={"spread": 0.0, "phase_deg": 0.0, "weights": [1.0, 0.0, -1.0], "colours": {}},
    validate=_validate,
    describe=_describe,
    summary=lambda s, rig, textures: {} if s is None else
    {"lamp_colour": {f"{t:g}": list(s.colour(t)) for t, _ in rig.lights()}},
    config=lambda s: {"spread": s.spread, "phase_deg": s.phase_deg, "weights": list(s.weights),
                      "colours": {k: list(c) for k, c in s.colours.items()}},
    light=lambda s, tilt_deg: s.colour(tilt_deg),
    note=_note,
    record=lambda s, job, tilt_deg, light: {"lamp_colour": [float(c) for c in s.colour(tilt_deg)]},
)
