"""Rendering a rig as a list of independent jobs, their executor, and the manifest.

A :class:`RenderJob` is one (texture, distance): it loads the scene once,
renders every unique light tilt of the rig (photometric, test and reference
roles), computes the ground-truth maps and writes the docs/DESIGN.md §3 layout.  Jobs
are plain picklable dataclasses holding no Mitsuba objects (this module does
not import Mitsuba at module level).  :func:`run_jobs` runs them in this
process (writing each file as soon as it is made), or through a
:mod:`pbrtex.executor` on local worker processes or a dask.distributed cluster:
there a job (:func:`render_job`) returns the encoded bytes of its files and
only this process writes them, so workers need no shared filesystem and a job
whose worker dies leaves no partial file (it is run again).

Reproducibility: every file is written atomically, so an existing file is a
complete one and a rerun skips it.  Each image's Mitsuba seed, and the seed of
its sensor-noise generator, is a stable hash (SHA-256) of the rig seed, the
texture, the distance label and the light angles: the same rig and seed give
byte-identical files whatever the job order, the number of workers, or how
often the run was interrupted and resumed.  (``mi.render`` itself is *not*
bitwise reproducible in ``llvm_ad_rgb`` across thread counts -- the film's
atomic adds run in varying order when the thread pool's work blocks split a
pixel's samples -- so :meth:`pbrtex.render.LoadedScene.render` accumulates
pixels with a deterministic per-pixel reduction; see its docstring and
``tests/test_render.py``.  The ground truth is deterministic too.)

The surface is the same world surface at every distance: one periodic tile per
texture (``textures.make_surface`` with the rig seed, the mesh spacing
``footprint / mesh_oversampling`` and a shape covering the farthest view plus
the margins), placed with its mean height at ``z = 0``; each distance only
crops a larger or smaller part of it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from . import io, truth
from .capture import EffectJob, ImageCapture, Product, TruthCapture, active_effects, light_strength
from .conventions import image_key
from .datasets import FORMAT, MANIFEST, RHO_NORMAL_CHANNELS, STDERR, flat_relpath, image_relpath, truth_relpath
from .executor import Executor, default_workers, make_executor
from .geometry import HeightTile, RenderSettings, View

__all__ = [
    "MARKER",
    "RenderJob",
    "JobResult",
    "stable_seed",
    "tile_shape",
    "make_jobs",
    "render_job",
    "run_jobs",
    "render_dataset",
    "write_manifest",
    "catalogue_record",
    "RenderFolderError",
    "default_workers",
]

#: Small file recording which rig/seed/variant a folder is being rendered with.
MARKER = ".pbrtex-render.json"

TRUTH_NAMES = ("height", "gradient", "albedo", "normal", "rho_normal", STDERR)


class RenderFolderError(ValueError):
    """The output folder holds something else than a render of this rig."""


# ----------------------------------------------------------------- seeds
def stable_seed(*parts: Any, bits: int = 32) -> int:
    """Deterministic integer seed from its parts: the leading ``bits`` of the SHA-256 of
    their ``str`` joined by U+001F (so ``("a", "bc")`` and ``("ab", "c")`` differ).

    Unlike Python's ``hash`` it does not change between processes.

    Parameters
    ----------
    *parts
        Values whose ``str`` identifies the stream (e.g. rig seed, texture,
        distance, elevation, tilt, purpose).
    bits : int
        Width of the result (32 for Mitsuba's sampler seed, up to 256).
    """
    text = "\x1f".join(str(p) for p in parts).encode("utf-8")
    return int.from_bytes(hashlib.sha256(text).digest(), "big") >> (256 - bits)


# ----------------------------------------------------------------- geometry
def mesh_spacing(rig: Any) -> float:
    """World units between mesh vertices: the near footprint / mesh oversampling."""
    return float(rig.footprint) / float(rig.mesh_oversampling)


def tile_shape(rig: Any) -> tuple[int, int]:
    """Samples ``(N, M)`` of the surface tile: the farthest view plus the margins.

    So no view (and no shadow cast into it from the margin) sees the tile
    repeat.  Rounded up to even counts.
    """
    s = mesh_spacing(rig)
    far = list(rig.distances)[-1]
    vh, vw = rig.view_size(far)
    m2 = 2.0 * float(rig.margin)
    n = int(math.ceil((vh + m2) / s - 1e-9))
    m = int(math.ceil((vw + m2) / s - 1e-9))
    return n + n % 2, m + m % 2


# ----------------------------------------------------------------- jobs
@dataclass(frozen=True)
class ImageSpec:
    """One image of a job (angles in degrees, as in the manifest)."""

    tilt_deg: float
    roles: tuple[str, ...]
    relpath: str
    seed: int
    sensor_seed: int
    #: Files the rig's capture effects render with the image: ``(name, relpath)`` of each
    #: :class:`pbrtex.capture.Product` (a share map, a flat field).
    products: tuple[tuple[str, str], ...] = ()
    #: Their Mitsuba seeds, in the order of :attr:`products` (the image's own, or one shared by every
    #: texture: :attr:`pbrtex.capture.Product.seed`).
    product_seeds: tuple[int, ...] = ()


@dataclass
class JobResult:
    """What a job did: ``rendered`` images, ``truth`` maps written, seconds spent."""

    texture: str
    distance: str
    rendered: int = 0
    truth: int = 0
    seconds: float = 0.0
    max_missed: float = 0.0
    #: CPU seconds (this process, all threads) spent computing the truth maps.
    truth_cpu_seconds: float = 0.0


@dataclass(frozen=True)
class RenderJob:
    """Render one (texture, distance) of a rig into ``out``.

    Attributes
    ----------
    rig : Rig
        The rig (picklable dataclass from :mod:`pbrtex.rig`).
    texture : str
        Texture id.
    distance : str
        Distance label.
    out : str
        Dataset folder.
    variant : str
        Resolved Mitsuba variant (``llvm_ad_rgb`` or ``scalar_rgb``).
    force : bool
        Re-render files that already exist.
    threads : int or None
        Dr.Jit worker threads (None: all cores).
    todo : frozenset of str, optional
        Relative paths of the files still to make (None: those missing under
        ``out``, every file with ``force``).  :func:`run_jobs` sets it from
        the folder, so a worker that cannot see ``out`` makes only those.
    """

    rig: Any
    texture: str
    distance: str
    out: str
    variant: str
    force: bool = False
    threads: int | None = None
    todo: frozenset[str] | None = None

    # ------------------------------------------------------------- plan
    @property
    def elevation_deg(self) -> float:
        return float(self.rig.elevation_deg)

    def view(self) -> View:
        """The camera of the job's distance."""
        rig = self.rig
        return View(tuple(rig.image_size), float(rig.footprint_at(self.distance)), rig.camera,
                    float(rig.camera_distance(self.distance)))

    def settings(self) -> RenderSettings:
        """The job's :class:`pbrtex.geometry.RenderSettings` (every capture effect's ``scene`` hook for
        the texture: its own specular reflection, say)."""
        return self.rig.render_settings(self.texture)

    def effect_job(self) -> EffectJob:
        """The job as the capture effects' hooks see it (:class:`pbrtex.capture.EffectJob`)."""
        return EffectJob(self.rig, self.texture, self.distance, self.view(), self.settings(), self.variant)

    def effects(self) -> list[tuple[Any, Any]]:
        """The rig's active capture effects ``(entry, settings)``, in registration order."""
        return active_effects(self.rig)

    def product_table(self) -> dict[str, tuple[Any, Any, Product]]:
        """Product name -> ``(effect entry, its settings, Product)`` of the job's per-image files."""
        ej = self.effect_job()
        out: dict[str, tuple[Any, Any, Product]] = {}
        for entry, st in self.effects():
            for prod in (entry.products(st, ej) if entry.products is not None else ()):
                if prod.name in out:
                    raise ValueError(f"capture effects {out[prod.name][0].name!r} and {entry.name!r} both write "
                                     f"a product {prod.name!r}")
                out[prod.name] = (entry, st, prod)
        return out

    def share_maps(self) -> list[str]:
        """Names of the per-light truth maps the effects render with each image (e.g. ``specular`` for a
        glossy texture, ``indirect`` with inter-reflections), in order."""
        return [name for name, (_, _, p) in self.product_table().items() if p.folder == "truth"]

    def effect_truth_maps(self) -> dict[str, tuple[Any, Any, tuple[str, ...]]]:
        """Per-light truth map name -> ``(effect entry, its settings, channels)`` of the active effects."""
        ej = self.effect_job()
        out: dict[str, tuple[Any, Any, tuple[str, ...]]] = {}
        for entry, st in self.effects():
            for name, ch in (entry.truth_maps(st, ej) if entry.truth_maps is not None else {}).items():
                if name in out or name in TRUTH_NAMES or name == "lit":
                    raise ValueError(f"capture effect {entry.name!r}: truth map {name!r} is already written")
                out[name] = (entry, st, tuple(ch))
        return out

    def images(self) -> list[ImageSpec]:
        """The job's images, one per unique tilt of the rig, in rig order."""
        rig, e = self.rig, self.elevation_deg
        out = []
        products = list(self.product_table().values())
        el = math.radians(e)
        for tilt_deg, roles in rig.lights():
            t = float(tilt_deg)
            tl = math.radians(t)
            rel = image_relpath(self.texture, self.distance, el, tl)
            key = (rig.seed, self.texture, self.distance, int(round(e)), int(round(t)) % 360)
            seed = stable_seed(*key, "mitsuba") if rig.camera_samples == "per_light" else self.camera_seed()
            prods, seeds = [], []
            for _, _, p in products:
                prods.append((p.name, flat_relpath(self.texture, self.distance, el, tl) if p.folder == "flat"
                              else truth_relpath(self.texture, self.distance, p.name, el, tl)))
                seeds.append(seed if p.seed is None else
                             stable_seed(rig.seed, self.distance, int(round(e)), int(round(t)) % 360, p.seed))
            out.append(ImageSpec(t, tuple(roles), rel, seed, stable_seed(*key, "sensor", bits=128), tuple(prods),
                                 tuple(seeds)))
        return out

    def camera_seed(self) -> int:
        """The Mitsuba seed of every image of the job with ``camera_samples = "shared"`` (the same camera
        samples under every light)."""
        return stable_seed(self.rig.seed, self.texture, self.distance, int(round(self.elevation_deg)), "camera")

    def truth_files(self) -> list[tuple[str, str, float | None]]:
        """``(name, relpath, tilt_deg or None)`` of the job's ground-truth maps."""
        e = math.radians(self.elevation_deg)
        out: list[tuple[str, str, float | None]] = [
            (n, truth_relpath(self.texture, self.distance, n), None) for n in TRUTH_NAMES]
        images = self.images()
        for name in ["lit", *self.effect_truth_maps()]:
            for img in images:
                out.append((name, truth_relpath(self.texture, self.distance, name, e, math.radians(img.tilt_deg)),
                            img.tilt_deg))
        return out

    def fold_rays(self) -> int:
        """Rays per fold pixel of the exact truth at this distance (both patterns)."""
        n = truth.fold_rays_per_axis(float(self.rig.footprint_at(self.distance)), mesh_spacing(self.rig),
                                     int(self.rig.truth_samples))
        return 2 * n * n

    def records(self, group: str | None = None) -> list[dict[str, Any]]:
        """Manifest records of the job's files (without ``sha256``)."""
        rig = self.rig
        ej = self.effect_job()
        effects = self.effects()
        products = self.product_table()
        maps = self.effect_truth_maps()
        base = {"texture": self.texture, "group": group, "distance": self.distance,
                "camera_distance": float(rig.camera_distance(self.distance)),
                "footprint": float(rig.footprint_at(self.distance)),
                "camera": rig.camera, "image_size": list(rig.image_size)}
        recs = []
        for img in self.images():
            light = [float(v) for v in rig.light_vector(img.tilt_deg)]
            angles = {"elevation_deg": self.elevation_deg, "tilt_deg": img.tilt_deg, "light": light}
            r = {**base, "path": img.relpath, "kind": "image", **angles, "roles": list(img.roles), "seed": img.seed}
            for entry, st in effects:
                if entry.record is not None:
                    r.update(entry.record(st, ej, img.tilt_deg, light))
            recs.append(r)
            for (name, rel), seed in zip(img.products, img.product_seeds):
                entry, st, prod = products[name]
                method = entry.method(name, st, ej) if entry.method is not None else ""
                if prod.folder == "flat":
                    recs.append({**base, "path": rel, "kind": "flat", **angles, "seed": seed, **prod.record,
                                 "method": method})
                else:
                    recs.append({**base, "path": rel, "kind": "truth", "name": name, **angles, **prod.record,
                                 "truth_method": method})
        fold_rays = self.fold_rays()
        for name, rel, tilt in self.truth_files():
            channels = None
            if name in maps:
                entry, st, channels = maps[name]
                method = entry.method(name, st, ej) if entry.method is not None else ""
            else:
                method = truth.describe(name, rig.camera, int(rig.truth_samples), fold_rays) + "".join(
                    entry.note(name, st, ej) for entry, st in effects if entry.note is not None)
            r = {**base, "path": rel, "kind": "truth", "name": name, "truth_method": method}
            if channels is not None:  # a capture effect's map: the reader takes its channels from here
                r["channels"] = list(channels)
            if tilt is not None:
                r.update(elevation_deg=self.elevation_deg, tilt_deg=tilt,
                         light=[float(v) for v in rig.light_vector(tilt)])
            recs.append(r)
        return recs

    def pending(self) -> tuple[list[ImageSpec], list[str]]:
        """Images (with their products) and truth files still to make: those in :attr:`todo`, else
        those not yet on disk (all with ``force``)."""
        if self.todo is not None:
            want = self.todo.__contains__
        else:
            root = Path(self.out)
            want = (lambda rel: True) if self.force else (lambda rel: not (root / rel).is_file())
        imgs = [i for i in self.images() if want(i.relpath) or any(want(rel) for _, rel in i.products)]
        truth_rel = [rel for _, rel, _ in self.truth_files() if want(rel)]
        return imgs, truth_rel

    def pending_files(self) -> frozenset[str]:
        """Relative paths of every file a run of the job writes now (:meth:`pending`, images with their products)."""
        imgs, truth_rel = self.pending()
        return frozenset([i.relpath for i in imgs] + [rel for i in imgs for _, rel in i.products] + truth_rel)

    def work_units(self) -> int:
        """Progress units still to do: one per pending image, one for the truth maps."""
        imgs, truth_rel = self.pending()
        return len(imgs) + (1 if truth_rel else 0)

    # ------------------------------------------------------------- run
    def run(self, progress: Callable[[int], None] | Any | None = None) -> JobResult:
        """Render what is missing (:meth:`pending`) and write it under :attr:`out`, atomically, file by file
        as each is made (an interrupted job keeps its finished files).

        Parameters
        ----------
        progress : callable, optional
            Called with 1 after each image and after the truth maps.
        """
        root = Path(self.out)
        return self.produce(lambda rel, data: io.write_bytes(root / rel, data), progress)

    def produce(self, emit: Callable[[str, bytes], Any], progress: Callable[[int], None] | Any | None = None
                ) -> JobResult:
        """Render what is pending and hand each file to ``emit(relpath, encoded EXR bytes)`` as it is made.

        Writes nothing itself: :meth:`run` writes the files, :func:`render_job` collects them.  The bytes
        are a deterministic function of the job (seeds from :func:`stable_seed`).
        """
        with _small_pages():
            return self._produce(emit, progress)

    def _produce(self, emit: Callable[[str, bytes], Any], progress: Any) -> JobResult:
        t0 = time.perf_counter()
        res = JobResult(self.texture, self.distance)
        imgs, truth_rel = self.pending()
        if not imgs and not truth_rel:
            return res
        tick = _ticker(progress)

        def put(rel: str, chans: dict[str, Any]) -> None:
            emit(rel, io.encode_exr(chans))

        from . import render

        render.set_thread_count(self.threads)
        render.select_variant(self.variant)
        rig = self.rig
        ej = self.effect_job()
        effects = self.effects()
        products = self.product_table()
        scene = render.load_scene(surface_tile(rig, self.texture), ej.view, ej.settings, margin=float(rig.margin),
                                  variant=self.variant)
        scene.keep_hits = rig.camera_samples == "shared"
        cache: dict[str, Any] = {}

        def image_hooks(cap: ImageCapture) -> Callable[..., Any]:
            """``finish(radiance, kind, rng=None)``: every active effect's ``image`` hook, in order."""
            def finish(radiance: Any, kind: str, rng: np.random.Generator | None = None) -> Any:
                c = dataclasses.replace(cap, radiance=radiance, kind=kind, rng=rng)
                for entry, st in effects:
                    if entry.image is not None:
                        radiance = entry.image(radiance, st, c)
                return radiance
            return finish

        for img in imgs:
            L = rig.light_vector(img.tilt_deg)
            strength = light_strength(rig, img.tilt_deg)
            scene.set_light(L, strength)
            rgb = scene.render(img.seed)
            cap = ImageCapture(ej, img.tilt_deg, L, strength, img.seed, scene, rgb, cache, lambda r, k: r)
            cap.finish = image_hooks(cap)
            for (name, rel), seed in zip(img.products, img.product_seeds):
                entry, st, _ = products[name]
                cap.product_seed = seed
                put(rel, entry.render_product(name, st, cap))
            put(img.relpath, {"RGB": cap.finish(rgb, "image", np.random.default_rng(img.sensor_seed))})
            res.rendered += 1
            tick(1)
        if truth_rel:
            files = self.truth_files()
            lit_tilts = [t for n, _, t in files if n == "lit"]
            c0 = time.process_time()
            tr = scene.truth([rig.light_vector(t) for t in lit_tilts], samples=int(rig.truth_samples),
                             seed=stable_seed(rig.seed, self.texture, self.distance, "truth"))
            res.truth_cpu_seconds = time.process_time() - c0
            res.max_missed = float(1.0 - tr["hit"].min())
            rn = tr["rho_normal"].reshape(tr["rho_normal"].shape[:2] + (9,))
            maps = {"height": {"Z": tr["height"]},
                    "gradient": {"p": tr["p"], "q": tr["q"]},
                    "albedo": {"RGB": tr["albedo"]},
                    "normal": {"X": tr["normal"][..., 0], "Y": tr["normal"][..., 1], "Z": tr["normal"][..., 2]},
                    "rho_normal": {c: rn[..., i] for i, c in enumerate(RHO_NORMAL_CHANNELS)},
                    STDERR: stderr_channels(tr, self.elevation_deg, lit_tilts)}
            extra = self.effect_truth_maps()
            want = set(truth_rel)
            k = 0
            for name, rel, tilt in files:
                if name == "lit":
                    chans = {"Y": tr["lit"][k]}
                    k += 1
                elif name in extra:
                    if rel not in want:
                        continue
                    entry, st, _ = extra[name]
                    chans = entry.truth(name, st, TruthCapture(ej, float(tilt), rig.light_vector(tilt), tr))
                else:
                    chans = maps[name]
                if rel in want:
                    put(rel, chans)
                    res.truth += 1
            tick(1)
        del scene, cache
        res.seconds = time.perf_counter() - t0
        return res


def stderr_channels(truth: dict[str, Any], elevation_deg: float, tilts_deg: Sequence[float]
                    ) -> dict[str, np.ndarray]:
    """Channels of ``stderr.exr`` from :meth:`pbrtex.render.LoadedScene.truth` output (see
    :meth:`pbrtex.datasets.Dataset.truth_stderr`)."""
    se = truth["stderr"]
    h, w = truth["height"].shape
    out = {"height": se["height"], "p": se["p"], "q": se["q"], "normal": se["normal"],
           "albedo": se["albedo"].max(axis=-1), "rho_normal": se["rho_normal"].reshape(h, w, 9).max(axis=-1),
           "sampled": np.asarray(truth["fold"], np.float32)}
    e = math.radians(elevation_deg)
    for k, t in enumerate(tilts_deg):
        out["lit_" + image_key(e, math.radians(t))] = se["lit"][k]
    return out


@contextmanager
def _small_pages() -> Iterator[None]:
    """Large numpy arrays without transparent huge pages while a job runs (the setting restored afterwards).

    numpy advises Linux to back large arrays with huge pages (``madvise``); in a process holding a large
    Mitsuba scene the kernel then spends long in memory compaction on the page faults of the truth's and
    the surface's many large temporaries: measured on the thesis rig's T15/C job, truth 29.0 -> 21.1 and
    surface 4.4 -> 1.7 CPU-s, nearly all of it system time (``experiments/bench_render.py`` with
    ``NUMPY_MADVISE_HUGEPAGE=1`` / ``0``).  Only speed changes: the arrays and the files are the same.
    """
    core = getattr(np, "_core", None) or getattr(np, "core", None)
    setter = getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)
    if setter is None:  # pragma: no cover - a numpy without the switch
        yield
        return
    before = setter(False)
    try:
        yield
    finally:
        setter(before)


def _ticker(progress: Any) -> Callable[[int], None]:
    return (lambda n: None) if progress is None else progress


def surface_tile(rig: Any, texture: str) -> Any:
    """The render tile of a texture: the rig's surface with its mean height moved to ``z = 0``.

    The texture's entry comes from the rig's catalogue (:meth:`pbrtex.rig.Rig.texture_spec`).  The
    same tile serves every distance of the texture: a process keeps the last two it made
    (read-only arrays), so a worker that renders several distances of a texture makes its
    surface once.
    """
    spec = rig.texture_spec(texture)
    return _tile(_spec_key(spec), tile_shape(rig), mesh_spacing(rig), int(rig.seed))


def _spec_key(spec: Any) -> str:
    """A catalogue entry as JSON (hashable: the key of the tile cache; keys in the entry's own order, which
    :func:`_tile` keeps when it rebuilds the entry)."""
    import json

    return json.dumps(dataclasses.asdict(spec))


@functools.lru_cache(maxsize=2)
def _tile(spec_json: str, shape: tuple[int, int], spacing: float, seed: int) -> Any:
    import json

    from . import textures

    surf = textures.make_surface(textures.TextureSpec(**json.loads(spec_json)), shape, spacing, seed)
    h = np.asarray(surf.height, np.float64)
    tile = HeightTile((h - h.mean()).astype(np.float32), np.asarray(surf.albedo, np.float32),
                             float(surf.spacing))
    tile.height.flags.writeable = False
    tile.albedo.flags.writeable = False
    return tile


def make_jobs(rig: Any, out: str | os.PathLike[str], variant: str, textures: Sequence[str] | None = None,
              force: bool = False, threads: int | None = None) -> list[RenderJob]:
    """One job per (texture, distance), textures in order, nearest distance first."""
    tex = list(rig.textures if textures is None else textures)
    return [RenderJob(rig, t, d, str(out), variant, force, threads) for t in tex for d in rig.distances]


def render_job(job: RenderJob) -> tuple[JobResult, dict[str, bytes]]:
    """Run a job without writing anything: its result and its files, relative path -> encoded EXR bytes
    (the :mod:`pbrtex.executor` job function of :func:`run_jobs`; the client writes the files)."""
    files: dict[str, bytes] = {}
    res = job.produce(files.__setitem__)
    return res, files


def run_jobs(jobs: Sequence[RenderJob], workers: int = 1, progress: bool = True, scheduler: str | None = None,
             executor: Executor | None = None) -> list[JobResult]:
    """Run jobs: in this process (``workers=1``), in local worker processes or on a dask cluster.

    In this process each file is written as soon as it is made.  Otherwise
    the jobs (only the files still missing, :attr:`RenderJob.todo`) run
    through a :mod:`pbrtex.executor` and return their files' bytes, which
    this process writes atomically as each job completes: a worker needs
    pbrtex, not the output folder, and a job whose worker dies is run again
    and leaves no partial file.  A failing job, or Ctrl-C, stops the run (the
    other jobs are cancelled); every file already written is complete and
    kept, so a rerun resumes.  The files are the same bytes whichever runs them.

    Parameters
    ----------
    jobs : sequence of RenderJob
    workers : int
        Local processes (>= 1), each job with ``cpu_count // workers`` Dr.Jit threads.
    progress : bool
        Show a tqdm progress bar over images.
    scheduler : str, optional
        A running dask scheduler, ``tcp://HOST:PORT`` (``workers`` is then ignored; one Dr.Jit
        thread per job: start the workers with ``--nthreads 1``).
    executor : pbrtex.executor.Executor, optional
        Run the jobs on this one instead (e.g. a ``DaskExecutor`` of an existing client).

    Returns
    -------
    list of JobResult
        One per job, in the order of ``jobs`` (all zero for a job with nothing to do).
    """
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    results = [JobResult(j.texture, j.distance) for j in jobs]
    units = [j.work_units() for j in jobs]
    bar = _bar(sum(units), progress)
    try:
        if executor is None and not scheduler and int(workers) == 1:
            for k, j in enumerate(jobs):
                if units[k]:
                    results[k] = j.run(bar.update)
            return results
        # farthest distance of each texture first (the largest mesh: the longest job), so that the run does
        # not end on a long job while the other workers idle; a texture's jobs stay together (surface reuse)
        first = {t: k for k, t in reversed(list(enumerate(j.texture for j in jobs)))}
        todo = sorted((k for k in range(len(jobs)) if units[k]),
                      key=lambda k: (first[jobs[k].texture], -float(jobs[k].rig.camera_distance(jobs[k].distance))))
        if not todo:
            return results
        threads = 1 if (scheduler or executor is not None) else max(1, (os.cpu_count() or 1) // int(workers))
        batch = [replace(jobs[k], todo=jobs[k].pending_files(), threads=jobs[k].threads or threads) for k in todo]
        root = {k: Path(jobs[k].out) for k in todo}
        ex = executor if executor is not None else make_executor(int(workers), scheduler)
        try:
            for i, (res, files) in ex.map(render_job, batch):
                k = todo[i]
                for rel, data in files.items():
                    io.write_bytes(root[k] / rel, data)
                results[k] = res
                bar.update(units[k])
        finally:
            if executor is None:
                ex.close()
        return results
    finally:
        bar.close()


def _bar(total: int, show: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="img", desc="pbrtex render", disable=not show or total == 0,
                dynamic_ncols=True, leave=False)


# ----------------------------------------------------------------- folder & manifest
def _fingerprint(rig: Any, variant: str) -> dict[str, Any]:
    """What a folder's marker records and a resume must match: the rig (without its textures, which a
    later run may add to), the variant, the truth's version and the SHA-256 of the texture catalogue
    (its content, not its path: a moved project resumes; an edited catalogue does not)."""
    cfg = dict(rig.to_dict())
    cfg.pop("textures", None)
    cfg.pop("catalogue", None)
    return {"config": cfg, "variant": variant, "truth": truth.TRUTH_VERSION, "catalogue": rig.catalogue_sha256}


def _diff_keys(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            keys += _diff_keys(va, vb, f"{prefix}{k}.")
        elif va != vb:
            keys.append(prefix + k)
    return keys


def _prepare_folder(out: Path, fp: dict[str, Any], force: bool) -> tuple[bool, list[str]]:
    """Check/create the output folder; return (created, textures of an earlier manifest to keep)."""
    if out.exists() and not out.is_dir():
        raise RenderFolderError(f"output {out} exists and is not a folder")
    keep: list[str] = []
    created = False
    if out.is_dir() and any(out.iterdir()):
        marker = out / MARKER
        if not marker.is_file():
            if not force:
                what = "a dataset not rendered by pbrtex render" if (out / MANIFEST).is_file() else \
                    "files that are not a pbrtex render"
                raise RenderFolderError(f"output folder {out} holds {what}; choose another folder or use --force")
        else:
            try:
                old = io.read_json(marker)
            except io.PbrtexIOError:
                old = None
            old = _comparable(_normalise_json(old))
            new = _comparable(_normalise_json(fp))
            if isinstance(old, dict) and "catalogue" not in old and _packaged(new):
                # a marker of a pbrtex before the rig's catalogue key: that render used the packaged catalogue
                old = {**old, "catalogue": new["catalogue"]}
            if old != new and not force:
                diff = _diff_keys(old, new) if isinstance(old, dict) else ["(unreadable marker)"]
                raise RenderFolderError(
                    f"output folder {out} holds a render of a different rig (differs in: {', '.join(diff[:6])}); "
                    "choose another folder or use --force to re-render into it")
            if old == new and (out / MANIFEST).is_file():
                try:
                    keep = list(io.read_json(out / MANIFEST).get("textures", {}))
                except (io.PbrtexIOError, AttributeError):
                    keep = []
    else:
        created = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise io.PbrtexIOError(f"cannot create output folder {out}: {exc.strerror or exc}") from exc
    if not os.access(out, os.W_OK | os.X_OK):
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise io.PbrtexIOError(f"output folder {out} is not writable")
    try:
        io.write_json(out / MARKER, fp)
    except (OSError, io.PbrtexIOError) as exc:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise io.PbrtexIOError(f"output folder {out} is not writable: {exc}") from exc
    return created, keep


def _packaged(fp: dict[str, Any]) -> bool:
    """Whether a fingerprint's catalogue is the packaged catalogue as it is now."""
    from .textures.catalogue import catalogue_sha256

    try:
        return fp.get("catalogue") == catalogue_sha256()
    except ValueError:
        return False


def _remove_stale_temporaries(root: Path, textures: Iterable[str]) -> None:
    """Delete temporary files (``.<name>.<random>.part<ext>``) left by a killed run."""
    for t in textures:
        d = root / t
        if d.is_dir():
            for p in d.rglob(".*.part*"):
                if p.is_file():
                    p.unlink(missing_ok=True)


def _comparable(fp: Any) -> Any:
    """A fingerprint without the config's null values (a marker written when every capture effect was
    recorded, ``"sensor": null`` for none, compares equal to one that leaves them out) and without
    ``camera_samples = "per_light"`` (what a marker from before that key rendered)."""
    if isinstance(fp, dict) and isinstance(fp.get("config"), dict):
        cfg = {k: v for k, v in fp["config"].items() if v is not None}
        if cfg.get("camera_samples") == "per_light":   # a marker of a pbrtex before the key rendered so
            del cfg["camera_samples"]
        return {**fp, "config": cfg}
    return fp


def _normalise_json(obj: Any) -> Any:
    """Round-trip through JSON so tuples/lists and numpy scalars compare equal."""
    import json

    return json.loads(json.dumps(obj, sort_keys=True, default=io._json_default))


def write_manifest(rig: Any, out: str | os.PathLike[str], variant: str, textures: Sequence[str]) -> Path:
    """Write ``OUT/manifest.json`` from the files on disk (atomically).

    Every file of the given textures' jobs must exist; its SHA-256 is recorded.
    Per texture the manifest also gives its group, name and the AASR of the
    ground-truth gradient at each distance (``aasr`` = nearest distance), from the rig's catalogue,
    whose path and SHA-256 it records (``catalogue``, :func:`catalogue_record`).
    """
    root = Path(out)
    cat = rig.texture_specs
    files = []
    tex_meta: dict[str, Any] = {}
    errs = _TruthErrors()
    for t in textures:
        spec = cat.get(t)
        group = spec.group if spec is not None else None
        aasr_d = {}
        for d in rig.distances:
            job = RenderJob(rig, t, d, str(root), variant)
            for r in job.records(group):
                p = root / r["path"]
                if not p.is_file():
                    raise io.PbrtexIOError(f"{p}: missing; rerun pbrtex render to finish the dataset")
                r["sha256"] = io.sha256_file(p)
                files.append(r)
            errs.add(t, d, root, job)
            g = io.read_exr(root / truth_relpath(t, d, "gradient"), ("p", "q"))
            from .conventions import aasr

            aasr_d[d] = aasr(g[..., 0], g[..., 1])
        tex_meta[t] = {"group": group, "name": spec.name if spec is not None else None,
                       "aasr": aasr_d[list(rig.distances)[0]], "aasr_by_distance": aasr_d,
                       "surface_seed": int(rig.seed), "truth_error": {d: _stats_brief(errs.per_job[(t, d)])
                                                                      for d in rig.distances}}
    cfg = dict(rig.to_dict())
    cfg["textures"] = list(textures)
    from . import render
    from .registry import loaded_plugins

    truth_error = errs.summary(list(rig.distances))
    render.select_variant(variant)
    manifest = {
        "format": FORMAT,
        "source": "render",
        "config": cfg,
        "catalogue": catalogue_record(rig),
        "seeds": {"rig": int(rig.seed), "surface": int(rig.seed),
                  "image": "stable_seed(rig seed, texture, distance, elevation_deg, tilt_deg, 'mitsuba') "
                           "-> uint32 (SHA-256); per-file value in files[].seed",
                  "sensor": "numpy default_rng(stable_seed(..., 'sensor', bits=128))"},
        "versions": io.versions(),
        "variant": variant,
        "render": {"spp": render.effective_spp(rig.sampler, int(rig.spp)),
                   "pixel_filter": "box", "film": "hdrfilm rgb float32",
                   "mesh_spacing": mesh_spacing(rig), "tile_shape": list(tile_shape(rig)),
                   "height_origin": "tile mean height at z = 0",
                   "truth": {"method": "exact", "version": truth.TRUTH_VERSION, "samples": int(rig.truth_samples),
                             "fold_rays_per_pixel": {d: RenderJob(rig, textures[0], d, str(root), variant).fold_rays()
                                                     for d in rig.distances} if textures else {}}},
        "effects": effects_summary(rig, textures),
        "capture_effects": [{"name": entry.name, "method": entry.describe(st)} for entry, st in active_effects(rig)],
        "plugins": loaded_plugins(),
        "textures": tex_meta,
        "truth_error": truth_error,
        "files": files,
    }
    for entry, st in active_effects(rig):
        if entry.seeds is not None:
            manifest["seeds"].update(entry.seeds(st))
    path = root / MANIFEST
    io.write_json(path, manifest)
    return path


def catalogue_record(rig: Any) -> dict[str, Any]:
    """The manifest's ``catalogue``: the rig's texture catalogue, ``path`` (absolute), ``sha256`` of the
    file as the rig loaded it, and ``packaged`` (true for pbrtex's own ``textures.toml``)."""
    from .textures import default_catalogue_path

    p = rig.catalogue_path()
    return {"path": str(p), "sha256": rig.catalogue_sha256,
            "packaged": p.resolve() == default_catalogue_path().resolve()}


def effects_summary(rig: Any, textures: Sequence[str]) -> dict[str, Any]:
    """The manifest's ``effects``: :meth:`pbrtex.rig.Rig.effects` with the textures' own values of an
    effect (e.g. ``specular_by_texture``: where the catalogue changes the rig's specular reflection)."""
    return rig.effects(list(textures))


#: Kinds of ``truth_error`` and their ``stderr.exr`` channels (units: world, gradient, degrees, albedo, image, fraction).
TRUTH_ERROR_KINDS = ("height", "gradient", "normal", "albedo", "rho_normal", "lit")


def _stats(v: np.ndarray) -> dict[str, Any]:
    v = np.asarray(v, np.float64).ravel()
    if v.size == 0:
        return {"n": 0}
    return {"median": _g(np.median(v)), "p99": _g(np.percentile(v, 99)), "rms": _g(np.sqrt(np.mean(v * v))),
            "max": _g(v.max()), "sampled_fraction": _g(np.mean(v > 0)), "n": int(v.size)}


def _g(x: Any) -> float:
    """A float rounded to 6 significant digits (the maps are float32)."""
    return float(f"{float(x):.6g}")


def _stats_brief(d: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per (texture, distance): share of ray-sampled pixels and the lit-map error over partially lit pixels."""
    part = d["lit_partial"]
    return {"sampled_pixels": _g(d["sampled"].mean()) if d["sampled"].size else 0.0,
            "lit_partial_pixels": int(part.size),
            "lit_partial_median": _g(np.median(part)) if part.size else 0.0,
            "lit_partial_p99": _g(np.percentile(part, 99)) if part.size else 0.0,
            "normal_p99": _g(np.percentile(d["normal"], 99)) if d["normal"].size else 0.0}


class _TruthErrors:
    """Collects the per-pixel standard errors of the truth maps (``stderr.exr``) for the manifest."""

    def __init__(self) -> None:
        self.per_job: dict[tuple[str, str], dict[str, np.ndarray]] = {}

    def add(self, texture: str, distance: str, root: Path, job: "RenderJob") -> None:
        ch = io.read_exr_channels(root / truth_relpath(texture, distance, STDERR))
        e = math.radians(job.elevation_deg)
        lit, lit_se = [], []
        for name, rel, tilt in job.truth_files():
            if name == "lit":
                lit.append(io.read_exr(root / rel, "Y"))
                lit_se.append(ch["lit_" + image_key(e, math.radians(float(tilt)))])
        shape = (0,) + ch["height"].shape
        lit_a = np.stack(lit) if lit else np.zeros(shape)
        se_a = np.stack(lit_se) if lit_se else np.zeros(shape)
        self.per_job[(texture, distance)] = {
            "height": ch["height"], "gradient": np.maximum(ch["p"], ch["q"]), "normal": ch["normal"],
            "albedo": ch["albedo"], "rho_normal": ch["rho_normal"], "lit": se_a,
            "lit_partial": se_a[(lit_a > 0) & (lit_a < 1)], "sampled": ch["sampled"]}

    def summary(self, distances: Sequence[str]) -> dict[str, Any]:
        """``{kind: {distance: stats}}`` over every pixel of every texture (lit: and light; with ``partial``)."""
        out: dict[str, Any] = {}
        for kind in TRUTH_ERROR_KINDS:
            out[kind] = {}
            for d in distances:
                vals = [v[kind].ravel() for (t, dd), v in self.per_job.items() if dd == d]
                st = _stats(np.concatenate(vals)) if vals else {"n": 0}
                if kind == "lit":
                    part = [v["lit_partial"] for (t, dd), v in self.per_job.items() if dd == d]
                    st["partial"] = _stats(np.concatenate(part)) if part else {"n": 0}
                out[kind][d] = st
        sampled = {d: _g(np.mean(np.concatenate([v["sampled"].ravel() for (t, dd), v in self.per_job.items()
                                                    if dd == d]))) if self.per_job else 0.0 for d in distances}
        out["sampled_pixels"] = sampled
        out["note"] = ("estimated standard error of each truth map (0 where exact): median, 99th percentile, rms and "
                       "max over all pixels of all textures (lit: and lights; 'partial': pixels with 0 < lit < 1); "
                       "units: height world units, gradient max of p, q, normal degrees, albedo and rho_normal the "
                       "largest channel (rho_normal in image units), lit fraction of the footprint; sampled_fraction: "
                       "share of the values that are sampled (> 0); sampled_pixels: share of pixels whose geometric "
                       "maps were ray sampled (perspective fold pixels)")
        return out


def render_dataset(rig: Any, out: str | os.PathLike[str], textures: Sequence[str] | None = None,
                   variant: str | None = None, workers: int = 1, force: bool = False,
                   progress: bool = True, scheduler: str | None = None,
                   executor: Executor | None = None) -> tuple[Path, list[JobResult]]:
    """Render a rig into a dataset folder (resuming if it was started before).

    Parameters
    ----------
    rig : Rig
    out : path-like
        Dataset folder (created if needed).
    textures : sequence of str, optional
        Texture ids (default: the rig's).
    variant : str, optional
        ``auto``, ``llvm_ad_rgb`` or ``scalar_rgb`` (default: the rig's).
    workers : int
        Local worker processes.
    scheduler : str, optional
        Render on this running dask cluster, ``tcp://HOST:PORT`` (see :func:`run_jobs`).
    executor : pbrtex.executor.Executor, optional
        Render on this executor instead (see :func:`run_jobs`).
    force : bool
        Render into a folder holding another rig's render (or other files),
        re-rendering every file.
    progress : bool
        Show a progress bar.

    Returns
    -------
    manifest : Path
    results : list of JobResult

    Raises
    ------
    ValueError
        Unknown texture ids, bad variant, a folder holding another render.
    LLVMUnavailableError
        ``llvm_ad_rgb`` requested but unusable.
    pbrtex.io.PbrtexIOError
        The folder cannot be created or written.
    """
    from . import render

    cat = rig.texture_specs
    tex = list(rig.textures if textures is None else textures)
    if not tex:
        raise ValueError("textures: empty list")
    bad = [t for t in tex if t not in cat]
    if bad:
        raise ValueError(f"unknown texture id {bad[0]!r} in the rig's catalogue {rig.catalogue_path()}; "
                         f"valid ids: {', '.join(cat)}")
    if len(set(tex)) != len(tex):
        raise ValueError(f"textures: duplicate ids in {tex}")
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    active = render.resolve_variant(variant or rig.variant)
    root = Path(out)
    fp = _fingerprint(rig, active)
    _, keep = _prepare_folder(root, fp, force)
    _remove_stale_temporaries(root, tex)
    jobs = make_jobs(rig, root, active, tex, force=force)
    results = run_jobs(jobs, workers=workers, progress=progress, scheduler=scheduler, executor=executor)
    all_tex = tex + [t for t in keep if t not in tex and t in cat]
    # keep earlier textures only if their files are still complete
    final = []
    for t in all_tex:
        if t in tex or all((root / r["path"]).is_file() for d in rig.distances
                           for r in RenderJob(rig, t, d, str(root), active).records()):
            final.append(t)
    return write_manifest(rig, root, active, final), results
