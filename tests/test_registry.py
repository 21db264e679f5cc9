"""pbrtex.registry: entries, name checks, discovery of plug-ins by module and by path."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pbrtex import registry
from pbrtex.conventions import unit_lights


def _fn(*a, **k):
    return np.zeros((1, 1, 3))


def test_register_get_and_unknown_names():
    reg = registry.Registry("widget", registry.PredictionMethod, reserved=("ima",))
    e = reg.register(registry.PredictionMethod("flat", _fn, description="d"))
    assert reg.get("flat") is e and reg.names() == ["flat"] and "flat" in reg
    with pytest.raises(registry.RegistryError, match=r"unknown widget 'flta'; registered: flat"):
        reg.get("flta")
    with pytest.raises(registry.RegistryError, match=r"config\['x'\]: unknown widget 'nope'"):
        reg.check(["flat", "nope"], "config['x']")
    with pytest.raises(registry.RegistryError, match="reserved"):
        reg.register(registry.PredictionMethod("ima", _fn))
    with pytest.raises(registry.RegistryError, match="identifier"):
        reg.register(registry.PredictionMethod("two words", _fn))
    with pytest.raises(registry.RegistryError, match="expected a PredictionMethod"):
        reg.register(registry.FeatureFamily("flat", _fn))  # type: ignore[arg-type]


def test_same_name_twice_needs_replace():
    reg = registry.Registry("widget", registry.FeatureFamily)
    a = registry.FeatureFamily("f", _fn)
    reg.register(a)
    reg.register(a)  # the same entry again (a module imported twice) is fine
    b = registry.FeatureFamily("f", lambda i, v: {}, description="other")
    with pytest.raises(registry.RegistryError, match="already registered"):
        reg.register(b)
    assert reg.register(b, replace=True) is b and reg.get("f") is b


def test_register_cps_rejects_unknown_needs():
    with pytest.raises(registry.RegistryError, match="register_cps"):
        registry.register_cps("x_bad", _fn, white=True)


def test_plugin_by_path_registers_and_is_remembered(tmp_path):
    """A plug-in given as a .py path is imported once, registers its entry, and is listed for the
    worker processes; run in a fresh interpreter so the registries start clean."""
    plug = tmp_path / "myplug.py"
    plug.write_text(textwrap.dedent("""
        from pbrtex.registry import register_features
        COUNT = [0]
        def mean_grey(image, valid):
            return {"mean": float(image[valid].mean())}
        register_features("mean_grey", mean_grey, description="mean grey level")
    """))
    code = textwrap.dedent(f"""
        import numpy as np
        from pbrtex import registry
        registry.load_plugins([{str(plug)!r}])
        registry.load_plugins([{str(plug)!r}])
        f = registry.FEATURE_FAMILIES.get("mean_grey")
        img = np.array([[0.25, 0.75], [1.0, 0.0]])
        print(f.compute(img, img > 0.1)["mean"], registry.loaded_plugins() == [{str(plug)!r}])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0.6666666666666666", "True"]


def test_missing_plugin_is_named(tmp_path):
    with pytest.raises(registry.RegistryError, match="no such file"):
        registry.load_plugins([str(tmp_path / "absent.py")])
    with pytest.raises(registry.RegistryError, match="cannot import"):
        registry.load_plugins(["pbrtex_no_such_module_xyz"])


def test_unit_lights_one_validator():
    """Norms within the tolerance are normalised (a public capture ships 1 ± 4e-5); zero, far-off,
    horizon and bad shapes are refused with the culprit named."""
    S = unit_lights([[0.0, 0.6, 0.80004], [0.6, 0.0, 0.79996]], "L")
    assert np.allclose(np.linalg.norm(S, axis=1), 1.0, atol=1e-15)
    assert np.allclose(S[0], [0.0, 0.6, 0.80004] / np.linalg.norm([0.0, 0.6, 0.80004]))
    with pytest.raises(ValueError, match=r"L: light vectors must be unit length .* light 0 has norm 2"):
        unit_lights([[0.0, 0.0, 2.0]], "L")
    assert np.allclose(unit_lights([[0.0, 0.0, 2.0]], tol=None), [[0, 0, 1]])
    with pytest.raises(ValueError, match="zero vector"):
        unit_lights([[0.0, 0.0, 0.0]], tol=None)
    with pytest.raises(ValueError, match="above the horizon"):
        unit_lights([[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"expected shape \(K, 3\)"):
        unit_lights(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="at least 4"):
        unit_lights([[0, 0, 1.0]], min_count=4)
    with pytest.raises(ValueError, match="NaN"):
        unit_lights([[0, np.nan, 1.0]])
