"""pbrtex: texture recognition under changing imaging geometry, studied with
physically based rendering.

Pipeline stages, one module each (pure functions on numpy arrays):

=========================  ==================================================
:mod:`pbrtex.conventions`  axes, angles, light vectors, gradient ↔ normal, AASR
:mod:`pbrtex.textures`     procedural surface catalogue T1–T32 (height, albedo);
                           its data, and the default rigs, in ``pbrtex/data``
:mod:`pbrtex.rig`          the synthetic capture rig description (validated)
:mod:`pbrtex.render`       Mitsuba 3 scenes, rendering (and the earlier ray-cast truth)
                           (the only module importing mitsuba)
:mod:`pbrtex.truth`        exact footprint ground truth (clipping; chords for shadows)
:mod:`pbrtex.renderjobs`   the render as independent jobs, executor, resume, manifest
:mod:`pbrtex.sensor`       optional sensor model (noise, quantisation, gamma)
:mod:`pbrtex.colourspace`  transfer functions (sRGB, gamma): the one place
:mod:`pbrtex.cps`          4-source colour photometric stereo
:mod:`pbrtex.relight`      Lambertian rendering of a CPS result
:mod:`pbrtex.surface`      height from the CPS gradient, filled albedo
:mod:`pbrtex.resample`     area-overlap downsampling to a longer distance
:mod:`pbrtex.predict`      prediction to a longer camera distance
:mod:`pbrtex.register`     shift between a prediction and a far capture
:mod:`pbrtex.metrics`      image (CIE L*u*v*) and shape error measures
:mod:`pbrtex.features`     masked co-occurrence matrices and features
:mod:`pbrtex.classify`     feature selection, 1-NN, tilt estimation
:mod:`pbrtex.evaluation`   the thesis' experiments: registry, tables, figures
:mod:`pbrtex.datasets`     the dataset layout and its reader
:mod:`pbrtex.importer`     real photometric databases in and out
:mod:`pbrtex.io`           EXR / JSON files, hashes, atomic writes
:mod:`pbrtex.executor`     jobs in this process, local processes or on a dask cluster
=========================  ==================================================
"""

__version__ = "0.1.0"
