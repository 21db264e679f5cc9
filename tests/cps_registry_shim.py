"""TEMPORARY (remove at the merge of the photometric-stereo and feature registries): descriptors of
the three built-in CPS methods in :data:`pbrtex.registry.CPS_METHODS` and the name of the ``glcm``
feature family in :data:`pbrtex.registry.FEATURE_FAMILIES`, for this branch's tests only.

The evaluation asks ``registry.CPS_METHODS.get(name)`` (``uses_saturation_mask``, ``options``)
instead of testing method names; on this branch pbrtex.cps does not register its methods yet.
Each descriptor is registered only where the name is missing, so after the merge (pbrtex.cps
registers the real entries) this module does nothing.  Loaded as a plug-in
(:func:`pbrtex.registry.load_plugins`) by tests/test_evaluation.py, test_recognition.py and
test_predict_registry.py — collection imports them before any test runs, so a whole-suite run
has the descriptors everywhere, local worker processes included — and by hand:
``pbrtex evaluate --plugin tests/cps_registry_shim.py``.
"""

from __future__ import annotations

from pbrtex import cps, registry

#: Descriptor fields the evaluation relies on, as pbrtex.cps's entries will have them.
_NEEDS = {"least_squares": {"uses_saturation_mask": False},
          "barsky_petrou": {"uses_saturation_mask": True, "needs_white": True},
          "robust": {"uses_saturation_mask": True, "needs_white": True}}

for _name, _needs in _NEEDS.items():
    if _name not in registry.CPS_METHODS.names():
        registry.register_cps(_name, cps.METHODS[_name], options=tuple(cps.OPTIONS[_name]), **_needs)

if "glcm" not in registry.FEATURE_FAMILIES.names():  # pbrtex.features registers it after the merge
    registry.register_features("glcm", lambda image, valid, **options: {}, description="shim (tests)")
