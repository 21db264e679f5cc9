"""pbrtex: texture recognition under changing imaging geometry, studied with
physically based rendering.

Pipeline stages, one module each (pure functions on numpy arrays):

========================  ==================================================
:mod:`pbrtex.conventions`  axes, angles, light vectors, gradient ↔ normal, AASR
:mod:`pbrtex.textures`     procedural surface catalogue T1–T25 (height, albedo)
:mod:`pbrtex.rig`          the synthetic capture rig description (validated)
:mod:`pbrtex.truth`        exact ground truth: footprint means at any distance
:mod:`pbrtex.render`       Mitsuba 3 scenes and rendering (the only mitsuba user)
:mod:`pbrtex.cps`          4-source colour photometric stereo
:mod:`pbrtex.relight`      Lambertian rendering of a CPS result
:mod:`pbrtex.predict`      prediction to a longer camera distance
:mod:`pbrtex.register`     shift between a prediction and a far capture
:mod:`pbrtex.metrics`      image (CIE L*u*v*) and shape error measures
:mod:`pbrtex.features`     masked co-occurrence matrices and features
:mod:`pbrtex.classify`     feature selection, 1-NN, tilt estimation
:mod:`pbrtex.datasets`     the dataset layout and its reader
:mod:`pbrtex.io`           EXR / JSON files, hashes, atomic writes
========================  ==================================================
"""

__version__ = "0.1.0"
