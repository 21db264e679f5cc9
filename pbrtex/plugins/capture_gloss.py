"""The ``[specular]`` capture effect: a glossy (specular) reflection on the surface besides its
Lambertian albedo (docs/DESIGN.md §2, §3; docs/EFFECTS.md).

Rig table: ``model`` (``"dichromatic"``, default, or ``"roughplastic"``), ``weight``, ``roughness``
(GGX α), ``ior`` (:class:`pbrtex.geometry.Specular`).  A texture's catalogue entry may set its own
``specular = {weight, roughness, ior}`` over the rig's (weight 0: a matte texture).  With each image
of a glossy texture the render writes ``truth/specular_eEEE_tTTT.exr``: the share
``mean_c(specular)/mean_c(image)`` of the grey radiance that the specular reflection carries, from the
same samples with the albedo texture set to 0 (:meth:`pbrtex.render.LoadedScene.render`).
"""

from __future__ import annotations

from dataclasses import asdict, replace
from typing import Any, Mapping

from pbrtex import render
from pbrtex.capture import Product
from pbrtex.geometry import SPECULAR_MODELS, RenderSettings, Specular
from pbrtex.registry import register_effect
from pbrtex.rig import RigChecker

__all__ = ["SPECULAR_DEFAULTS", "specular_from", "texture_specular"]

#: Defaults of the ``[specular]`` table (:class:`pbrtex.geometry.Specular`).
SPECULAR_DEFAULTS: dict[str, Any] = {"model": "dichromatic", "weight": 1.0, "roughness": 0.2, "ior": 1.5}


def specular_from(table: Mapping[str, Any], ck: RigChecker | None = None, key: str = "specular",
                  base: Mapping[str, Any] | None = None) -> Specular:
    """A :class:`pbrtex.geometry.Specular` from a ``[specular]`` table over ``base`` (default
    :data:`SPECULAR_DEFAULTS`).

    Raises
    ------
    RigError
        A bad value (the message names ``key`` and the field).
    """
    ck = ck or RigChecker({})
    s = {**(base or SPECULAR_DEFAULTS), **table}
    model = ck.choice(f"{key}.model", s["model"], SPECULAR_MODELS)
    weight = ck.number(f"{key}.weight", s["weight"], lo=0.0, hi=1.0)
    rough = ck.number(f"{key}.roughness", s["roughness"], lo=0.0, hi=1.0, lo_open=True)
    ior = ck.number(f"{key}.ior", s["ior"], lo=1.0, lo_open=True)
    return Specular(model=model, weight=weight, roughness=rough, ior=ior)


def _own(base: Specular | None, spec: Any) -> Specular | None:
    """The specular reflection of a texture (its catalogue entry ``spec``, a
    :class:`pbrtex.textures.TextureSpec`, or None): the entry's values over the rig's; None at weight 0."""
    if base is None:
        return None
    if spec is None:
        return base
    own = getattr(spec, "specular", None) or {}
    out = specular_from(own, key=f"textures [{spec.id}].specular", base=asdict(base)) if own else base
    return out if out.weight > 0 else None


def texture_specular(rig: Any, texture: str) -> Specular | None:
    """The specular reflection of a texture in a rig: the rig's ``[specular]`` table with the texture's
    values in the rig's catalogue (``specular = {weight, roughness, ior}``) over it; None without the table
    or at weight 0."""
    base = rig.capture_effects.get("specular")
    return None if base is None else _own(base, rig.texture_spec(texture))


def _scene(st: RenderSettings, base: Specular, spec: Any) -> RenderSettings:
    return replace(st, specular=_own(base, spec))


def _products(base: Specular, job: Any) -> tuple[Product, ...]:
    return (Product("specular"),) if texture_specular(job.rig, job.texture) is not None else ()


def _render_product(name: str, base: Specular, capture: Any) -> dict[str, Any]:
    part = capture.scene.render(capture.seed, part="specular")
    return {"Y": render.radiance_share(part, capture.radiance)}


def _method(name: str, base: Specular, job: Any) -> str:
    path = job.settings.integrator == "path"
    return ("mean_c(specular)/mean_c(image): specular is the same render (same seed, same samples) with the "
            "albedo texture set to 0, " + ("the direct light only (path integrator at max_depth 2), " if path
                                          else "") +
            "so the share is the exact split of the rendered pixel (float32 rounding); as an estimate of the "
            "expected share it has the Monte Carlo error of the pixel (spp samples)")


def _note(name: str, base: Specular, job: Any) -> str:
    spec = texture_specular(job.rig, job.texture)
    if spec is None or name not in ("albedo", "rho_normal"):
        return ""
    if spec.model == "dichromatic":
        return ("; of the Lambertian body of albedo rho: the images add the specular reflection "
                "(truth/specular_*)")
    return ("; of a Lambertian body of albedo rho: the roughplastic body is not Lambertian (Fresnel "
            "transmission through the rough interface, k rho cos/pi with k from 0.99 at GGX alpha 0.01 to "
            "0.55 at 0.5, pbrtex.render.Specular) and the images add its specular reflection "
            "(truth/specular_*)")


def _summary(base: Specular | None, rig: Any, texture_ids: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {"specular": None if base is None else asdict(base)}
    if base is not None and texture_ids is not None:
        own = {t: texture_specular(rig, t) for t in texture_ids}
        out["specular_by_texture"] = {t: (None if v is None else asdict(v)) for t, v in own.items() if v != base}
    return out


def describe(s: Specular) -> str:
    """The manifest's method text of the specular reflection."""
    return (f"specular ({s.model}, weight {s.weight:g}, GGX alpha {s.roughness:g}, ior {s.ior:g}; "
            "truth/specular_*)")


register_effect(
    name="specular",
    options=SPECULAR_DEFAULTS,
    validate=lambda table, rig, ck: specular_from(table, ck),
    describe=describe,
    summary=_summary,
    config=asdict,
    scene=_scene,
    products=_products,
    render_product=_render_product,
    method=_method,
    note=_note,
)
