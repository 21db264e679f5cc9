"""Built-in plug-ins: one module per method, feature family or capture effect beyond the stage
modules' own, each registering itself through :mod:`pbrtex.registry` exactly as an outside
plug-in does.  :func:`pbrtex.registry.load_plugins` imports every module of this package (names
starting with ``_`` excepted), so adding one is adding a file here."""
