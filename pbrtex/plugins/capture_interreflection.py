"""Inter-reflections as a capture effect: the ``path`` integrator (docs/DESIGN.md §2, §3; docs/EFFECTS.md).

Switched on by the rig's own keys, not a table: ``integrator = "path"`` with ``max_depth`` ≥ 2
bounces (2: the direct light only).  With each image the render writes
``truth/indirect_eEEE_tTTT.exr``: the share of the grey radiance that light reflected more than once
carries, ``(image − direct)/image``, ``direct`` being the same samples rendered by the path integrator
at ``max_depth`` 2 (:meth:`pbrtex.render.LoadedScene.render`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pbrtex import render
from pbrtex.capture import Product
from pbrtex.registry import register_effect

__all__ = ["Interreflection"]


@dataclass(frozen=True)
class Interreflection:
    """Inter-reflections up to ``max_depth`` path vertices (Mitsuba's ``path`` integrator)."""

    max_depth: int


def _validate(table: None, rig: Any, ck: Any) -> Interreflection | None:
    if rig.integrator != "path":
        return None
    if rig.max_depth < 2:
        raise ck.fail("max_depth", f"the path integrator needs max_depth >= 2, got {rig.max_depth}")
    return Interreflection(int(rig.max_depth))


def _render_product(name: str, s: Interreflection, capture: Any) -> dict[str, Any]:
    rgb = capture.radiance
    direct = capture.scene.render(capture.seed, part="direct")
    return {"Y": render.radiance_share(rgb - direct, rgb)}


def _method(name: str, s: Interreflection, job: Any) -> str:
    return ("(image - direct)/image in grey (mean_c), direct = the path integrator at max_depth 2 with the same "
            "seed: the same random numbers up to the first bounce, so image - direct is exactly the "
            "inter-reflected light of the rendered samples; Monte Carlo error of the pixel as an estimate")


def _note(name: str, s: Interreflection, job: Any) -> str:
    return "; direct light only (inter-reflected light reaches shadowed points: truth/indirect_*)" if name == "lit" else ""


register_effect(
    name="interreflection",
    options={},
    table=False,
    validate=_validate,
    describe=lambda s: f"inter-reflections (path, max_depth {s.max_depth}; truth/indirect_*)",
    summary=lambda s, rig, textures: {"interreflection": None if s is None else
                                      {"integrator": "path", "max_depth": s.max_depth}},
    products=lambda s, job: (Product("indirect"),),
    render_product=_render_product,
    method=_method,
    note=_note,
)
