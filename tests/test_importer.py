"""Tests of pbrtex.importer and ``pbrtex import`` on small databases written here."""

from __future__ import annotations

import json
import math
import zlib
import struct
from pathlib import Path

import numpy as np
import pytest

from pbrtex import datasets, importer, io
from pbrtex.importer import DatabaseError, ImportOptions

E55 = 55.0
TILTS12 = tuple(range(0, 360, 30))
REF = (10, 100, 190, 280)
HALF_STEP = 0.5 / 255


def srgb(x):
    import colour

    return np.asarray(colour.cctf_encoding(np.clip(np.asarray(x, np.float64), 0, 1), function="sRGB"))


def make_db(root: Path, textures=("T1", "T2"), distances=("A", "B"), tilts=TILTS12 + REF, size=(6, 7),
            bits=8, fmt="png", seed=0, groups=None, elevation=E55, gamma="srgb"):
    """Write a real-format database of random linear images; return {(t, d, tilt): linear}."""
    rng = np.random.default_rng(seed)
    groups = groups or {"T1": "isotropic", "T2": "rough", "T3": "directional"}
    rows, truth = [], {}
    root.mkdir(parents=True, exist_ok=True)
    for t in textures:
        for d in distances:
            for tilt in tilts:
                lin = rng.uniform(0.002, 0.98, size=size + (3,))
                codes = importer.encode_values(lin, bits, gamma)
                rel = f"{t}/{d}/img_{tilt:03d}.{fmt}"
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                if fmt == "png":
                    importer.write_png(root / rel, codes)
                elif fmt == "tif":
                    import tifffile

                    tifffile.imwrite(root / rel, codes, photometric="rgb")
                truth[(t, d, tilt)] = lin
                rows.append({"texture": t, "group": groups.get(t, ""), "distance": d,
                             "elevation_deg": elevation, "tilt_deg": tilt, "path": rel})
    importer.write_index(rows, root / "index.csv")
    return truth


def read_rows(root: Path):
    import csv

    with open(root / "index.csv") as f:
        return list(csv.DictReader(f))


def write_rows(root: Path, rows, cols=None):
    import csv

    cols = cols or list(rows[0])
    with open(root / "index.csv", "w", newline="") as f:
        w = csv.DictWriter(f, cols, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def assert_nothing_written(out: Path):
    assert not out.exists()
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    assert leftovers == []


# ------------------------------------------------------------------ values
def test_decode_values_hand_worked():
    codes = np.array([0, 10, 128, 255], np.uint8)
    v = codes / 255
    want = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(importer.decode_values(codes, 8, "srgb"), want, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(importer.decode_values(codes, 8, 2.2), v ** 2.2, rtol=1e-6)
    np.testing.assert_allclose(importer.decode_values(codes, 8, "linear"), v, rtol=1e-6)
    c16 = np.array([0, 1, 65535], np.uint16)
    np.testing.assert_allclose(importer.decode_values(c16, 16, "linear"), [0, 1 / 65535, 1], rtol=1e-6)
    assert importer.decode_values(np.array([0.25], np.float32), None).tolist() == [0.25]
    with pytest.raises(ValueError, match="codes outside"):
        importer.decode_values(np.array([256]), 8)
    with pytest.raises(ValueError, match="8 or 16"):
        importer.decode_values(codes, 12)


def test_encode_inverts_decode_exactly_on_codes():
    for bits in (8, 16):
        codes = np.arange(1 << bits, dtype=np.uint8 if bits == 8 else np.uint16)
        for g in ("srgb", 2.2, "linear"):
            lin = importer.decode_values(codes, bits, g)
            assert np.array_equal(importer.encode_values(lin, bits, g), codes), (bits, g)
    # clipping and NaN
    assert importer.encode_values([-1.0, 2.0, np.nan], 8).tolist() == [0, 255, 0]


def test_parse_gamma_and_options():
    assert importer.parse_gamma("sRGB") == "srgb"
    assert importer.parse_gamma("1") == "linear"
    assert importer.parse_gamma("2.2") == 2.2
    for bad in ("gamma", "0", "-1", "nan"):
        with pytest.raises(ValueError, match="gamma"):
            importer.parse_gamma(bad)
    assert importer.parse_distances("A=1, B=1.5,C=2") == {"A": 1.0, "B": 1.5, "C": 2.0}
    for bad in ("A", "A=0", "A=x", "A=1,A=2", "../x=1"):
        with pytest.raises(ValueError):
            importer.parse_distances(bad)
    assert importer.parse_tilts("0,90,180,-90") == (0.0, 90.0, 180.0, 270.0)
    with pytest.raises(ValueError, match="twice"):
        importer.parse_tilts("0,360")
    with pytest.raises(ValueError, match=">= 3"):
        ImportOptions(photometric_tilts_deg=(0, 180)).checked()


# ------------------------------------------------------------------ PNG codec
def _filtered_png16(a: np.ndarray, ftypes) -> bytes:
    """A 16-bit PNG whose rows use the given filter types (forward filters done here, per spec)."""
    h, w, c = a.shape
    bpp = 2 * c
    raw = a.astype(">u2").view(np.uint8).reshape(h, w * bpp).astype(np.int32)
    out = []
    for r in range(h):
        x = raw[r]
        up = raw[r - 1] if r else np.zeros_like(x)
        left = np.concatenate([np.zeros(bpp, np.int32), x[:-bpp]])
        ul = np.concatenate([np.zeros(bpp, np.int32), up[:-bpp]])
        f = ftypes[r % len(ftypes)]
        if f == 0:
            pred = 0
        elif f == 1:
            pred = left
        elif f == 2:
            pred = up
        elif f == 3:
            pred = (left + up) // 2
        else:
            p = left + up - ul
            pa, pb, pc = abs(p - left), abs(p - up), abs(p - ul)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, ul))
        out.append(bytes([f]) + ((x - pred) % 256).astype(np.uint8).tobytes())

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ct = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, ct, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"".join(out))) + chunk(b"IEND", b""))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_png16_decoder_all_filters(tmp_path, channels):
    rng = np.random.default_rng(3)
    a = rng.integers(0, 65536, size=(9, 11, channels), dtype=np.uint16)
    a[2:5, 3:8] = 40000  # flat patch: exercises equal-predictor ties of Paeth
    p = tmp_path / "f.png"
    p.write_bytes(_filtered_png16(a, [0, 1, 2, 3, 4, 4, 3, 1, 2]))
    info = importer.probe_image(p)
    assert info == importer.ImageInfo((9, 11), channels, 16, "png")
    got, _ = importer.read_image(p)
    want = np.repeat(a[:, :, :1], 3, axis=2) if channels <= 2 else a[:, :, :3]
    assert got.dtype == np.uint16 and np.array_equal(got, want)


def test_png_writer_round_trip_8_and_16(tmp_path):
    rng = np.random.default_rng(4)
    for dtype in (np.uint8, np.uint16):
        a = rng.integers(0, np.iinfo(dtype).max + 1, size=(5, 6, 3), dtype=dtype)
        importer.write_png(tmp_path / "x.png", a)
        got, info = importer.read_image(tmp_path / "x.png")
        assert info.bits == (8 if dtype == np.uint8 else 16)
        assert np.array_equal(got, a)
    # grey is replicated
    g = rng.integers(0, 256, size=(4, 3), dtype=np.uint8)
    importer.write_png(tmp_path / "g.png", g)
    got, info = importer.read_image(tmp_path / "g.png")
    assert info.channels == 1 and np.array_equal(got, np.repeat(g[:, :, None], 3, axis=2))


# ------------------------------------------------------------------ end to end
def test_import_8bit_srgb_round_trip(tmp_path):
    src, out = tmp_path / "db", tmp_path / "ds"
    truth = make_db(src)
    ds = importer.import_database(src, out)
    assert isinstance(ds, datasets.Dataset)
    ds2 = datasets.load(out)
    ds2.verify()
    assert ds2.textures == ["T1", "T2"]
    assert ds2.group("T1") == "isotropic" and ds2.group("T2") == "rough"
    assert ds2.distances("T1") == ["A", "B"]
    assert ds2.ratio("T1", "A", "B") == pytest.approx(1.5)  # default A=1, B=1.5
    assert ds2.footprint("T1", "A") is None
    assert not ds2.has_truth
    m = ds2.manifest
    assert m["format"] == "pbrtex-dataset/1" and m["source"] == "import"
    assert m["config"]["gamma"] == "srgb" and m["config"]["bits"] == 8
    assert m["config"]["distances_source"] == "default"
    assert m["versions"]["numpy"] == np.__version__
    worst = 0.0
    for (t, d, tilt), lin in truth.items():
        img = ds2.image(t, d, tilt)
        assert img.dtype == np.float32 and img.shape == (6, 7, 3)
        worst = max(worst, float(np.abs(srgb(img) - srgb(lin)).max()))
    assert worst <= HALF_STEP + 1e-6
    # roles: photometric tilts also test, reference tilts only reference
    assert [t for _, t in ds2.images("T1", "A", "photometric")] == [0, 90, 180, 270]
    assert [t for _, t in ds2.images("T1", "A", "reference")] == [10, 100, 190, 280]
    assert [t for _, t in ds2.images("T1", "A", "test")] == list(TILTS12)
    rec = next(r for r in m["files"] if r["path"] == "T1/A/images/e055_t030.exr")
    assert rec["roles"] == ["test"] and rec["kind"] == "image" and rec["camera_distance"] == 1.0
    assert rec["footprint"] is None and rec["elevation_deg"] == 55.0 and rec["tilt_deg"] == 30.0
    assert rec["source"]["path"] == "T1/A/img_030.png" and rec["source"]["line"] >= 2
    assert rec["source"]["sha256"] == io.sha256_file(src / "T1/A/img_030.png")
    assert "light" not in rec
    np.testing.assert_allclose(ds2.light("T1", "A", 90), [0, math.cos(math.radians(55)), math.sin(math.radians(55))],
                               atol=1e-12)
    assert [p.name for p in tmp_path.iterdir()] == sorted(["db", "ds"]) or set(p.name for p in tmp_path.iterdir()) == {"db", "ds"}


@pytest.mark.parametrize("fmt", ["tif", "png"])
def test_import_16bit(tmp_path, fmt):
    src, out = tmp_path / "db", tmp_path / "ds"
    truth = make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270, 45), bits=16, fmt=fmt)
    ds = importer.import_database(src, out, options=ImportOptions(bits=16))
    for (t, d, tilt), lin in truth.items():
        assert np.abs(srgb(ds.image(t, d, tilt)) - srgb(lin)).max() <= 0.5 / 65535 + 1e-6
    assert ds.manifest["files"][0]["source"]["bits"] == 16


def test_import_gamma_number_and_linear_exr(tmp_path):
    src, out = tmp_path / "db", tmp_path / "ds"
    truth = make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270), gamma=2.2)
    # one photometric image as EXR: taken as linear, no gamma or bits
    lin = np.full((6, 7, 3), 0.3, np.float32)
    io.write_exr(src / "T1/A/x.exr", {"RGB": lin})
    rows = read_rows(src)
    rows[0]["path"] = "T1/A/x.exr"
    write_rows(src, rows)
    ds = importer.import_database(src, out, options=ImportOptions(gamma=2.2))
    assert np.array_equal(ds.image("T1", "A", 0), lin)
    got = ds.image("T1", "A", 90)
    assert np.abs(got ** (1 / 2.2) - truth[("T1", "A", 90)] ** (1 / 2.2)).max() <= HALF_STEP + 1e-6


def test_flatfield_common_and_per_light(tmp_path):
    """Images = B·P_k·s_k, flat fields = ρw·P_k·s_k·sin ε: the correction leaves B times one constant."""
    src = tmp_path / "db"
    src.mkdir()
    h, w = 5, 8
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:h, 0:w]
    rows, frows, base, pat = [], [], {}, {}
    lights = [(55, 0), (55, 90), (55, 180), (55, 270), (30, 45)]
    for k, (e, t) in enumerate(lights):
        P = (1 + 0.4 * (xx / w) * np.cos(k) + 0.2 * (yy / h))[:, :, None] * np.array([1.0, 0.9, 1.1])
        s = 0.8 + 0.1 * k
        B = rng.uniform(0.1, 0.9, size=(h, w, 3))
        io.write_exr(src / f"img_{k}.exr", {"RGB": B * P * s})
        io.write_exr(src / f"ff_{k}.exr", {"RGB": 0.9 * P * s * math.sin(math.radians(e))})
        rows.append({"texture": "T1", "distance": "A", "elevation_deg": e, "tilt_deg": t, "path": f"img_{k}.exr"})
        frows.append({"elevation_deg": e, "tilt_deg": t, "path": f"ff_{k}.exr"})
        base[t], pat[t] = B, P * s
    write_rows(src, rows)
    importer.write_csv(src / "flatfield.csv", ["elevation_deg", "tilt_deg", "path"], frows)
    ds = importer.import_database(src, tmp_path / "ds")
    common = np.mean([(0.9 * pat[t]).mean(axis=(0, 1)) for t in (0, 90, 180, 270)], axis=0)
    for e, t in lights:
        np.testing.assert_allclose(ds.image("T1", "A", t), base[t] * common / 0.9, rtol=2e-6)
    rec = next(r for r in ds.manifest["files"] if r["tilt_deg"] == 45.0)
    assert rec["flatfield"]["path"] == "ff_4.exr"
    np.testing.assert_allclose(rec["flatfield"]["normaliser"], common, rtol=1e-6)  # EXR is float32
    assert ds.manifest["config"]["flatfield_normalise"] == "common"
    ds2 = importer.import_database(src, tmp_path / "ds2", options=ImportOptions(flatfield_normalise="per-light"))
    for e, t in lights:
        np.testing.assert_allclose(ds2.image("T1", "A", t), base[t] * pat[t].mean(axis=(0, 1)), rtol=2e-6)


def test_flatfield_png_shared_by_textures_and_errors(tmp_path):
    src, out = tmp_path / "db", tmp_path / "ds"
    make_db(src, textures=("T1", "T2"), distances=("A",), tilts=(0, 90, 180, 270))
    frows = []
    for t in (0, 90, 180, 270):
        importer.write_png(src / f"ff_{t}.png", np.full((6, 7, 3), 200, np.uint8))
        frows.append({"tilt_deg": t, "path": f"ff_{t}.png"})
    importer.write_csv(src / "flatfield.csv", ["tilt_deg", "path"], frows)
    ds = importer.import_database(src, out)
    # a uniform flat field, equal for all lights, changes nothing (common normaliser = its own gain)
    for r in ds.manifest["files"]:
        assert r["flatfield"]["path"] == f"ff_{int(r['tilt_deg'])}.png"
        codes, _ = importer.read_image(src / r["source"]["path"])
        np.testing.assert_allclose(ds.image(r["texture"], "A", r["tilt_deg"]), importer.decode_values(codes, 8),
                                   rtol=1e-6)
    # a flat field of another size
    importer.write_png(src / "ff_90.png", np.full((6, 8, 3), 200, np.uint8))
    with pytest.raises(DatabaseError, match=r"flatfield.csv line 3 \(ff_90.png\): flat field is 6×8"):
        importer.import_database(src, tmp_path / "o2")
    assert_nothing_written(tmp_path / "o2")
    # zero pixels: found only while decoding, after validation: nothing is left behind
    z = np.full((6, 7, 3), 200, np.uint8)
    z[0, 0] = 0
    importer.write_png(src / "ff_90.png", z)
    with pytest.raises(DatabaseError, match=r"ff_90.png has 3 pixel values <= 0"):
        importer.import_database(src, tmp_path / "o3")
    assert_nothing_written(tmp_path / "o3")
    # an image without a flat field
    importer.write_csv(src / "flatfield.csv", ["tilt_deg", "path"], frows[:3])
    with pytest.raises(DatabaseError, match=r"line \d+ \(T1/A/img_270.png\): no flat field"):
        importer.import_database(src, tmp_path / "o4")


def test_lights_csv_honoured_and_checked(tmp_path):
    src, out = tmp_path / "db", tmp_path / "ds"
    make_db(src, textures=("T1", "T2"), distances=("A", "B"), tilts=(0, 90, 180, 270, 30))
    e = math.radians(56)
    L90 = [0.02, math.cos(e), math.sin(e)]
    Lt2 = [math.cos(e), 0.01, math.sin(e)]
    lrows = [{"tilt_deg": 90, "x": L90[0] * 2, "y": L90[1] * 2, "z": L90[2] * 2},       # all textures/distances
             {"texture": "T2", "distance": "B", "tilt_deg": 0, "x": Lt2[0], "y": Lt2[1], "z": Lt2[2]}]
    cols = ["texture", "distance", "tilt_deg", "x", "y", "z"]
    importer.write_csv(src / "lights.csv", cols, lrows)
    ds = importer.import_database(src, out)
    for t in ("T1", "T2"):
        for d in ("A", "B"):
            np.testing.assert_allclose(ds.light(t, d, 90), np.array(L90) / np.linalg.norm(L90), atol=1e-12)
    np.testing.assert_allclose(ds.light("T2", "B", 0), np.array(Lt2) / np.linalg.norm(Lt2), atol=1e-12)
    # not measured: nominal
    np.testing.assert_allclose(ds.light("T1", "A", 0), [math.cos(math.radians(55)), 0, math.sin(math.radians(55))])
    assert ds.manifest["config"]["lights_csv"] is True
    # the y-down mistake: far from nominal
    bad = dict(lrows[0], y=-L90[1])
    importer.write_csv(src / "lights.csv", cols, [bad, lrows[1]])
    with pytest.raises(DatabaseError, match=r"lights.csv line 2: measured light .* from the nominal"):
        importer.import_database(src, tmp_path / "o2")
    importer.write_csv(src / "lights.csv", cols, [dict(lrows[0], z=-1)])
    with pytest.raises(DatabaseError, match=r"lights.csv line 2: light vector has z"):
        importer.import_database(src, tmp_path / "o3")
    importer.write_csv(src / "lights.csv", cols, [lrows[0], dict(lrows[1], texture="T9")])
    with pytest.raises(DatabaseError, match=r"lights.csv line 3: applies to no image"):
        importer.import_database(src, tmp_path / "o4")
    # equally specific rows for one image
    importer.write_csv(src / "lights.csv", cols, [dict(lrows[1], distance=""), dict(lrows[1], texture="")])
    with pytest.raises(DatabaseError, match=r"T2/B/img_000.png\): ambiguous: lines \[2, 3\]"):
        importer.import_database(src, tmp_path / "o5")
    for o in ("o2", "o3", "o4", "o5"):
        assert_nothing_written(tmp_path / o)


def test_distances_csv_and_option(tmp_path):
    src = tmp_path / "db"
    make_db(src, textures=("T1", "T2"), distances=("near", "far"), tilts=(0, 90, 180, 270))
    with pytest.raises(DatabaseError, match=r"no camera distance for distance label 'near'"):
        importer.import_database(src, tmp_path / "o1")
    ds = importer.import_database(src, tmp_path / "o2", options=ImportOptions(distances={"near": 2, "far": 3}))
    assert ds.distances("T1") == ["near", "far"] and ds.ratio("T2", "near", "far") == pytest.approx(1.5)
    importer.write_csv(src / "distances.csv", ["texture", "distance", "camera_distance", "footprint"],
                        [{"distance": "near", "camera_distance": 1, "footprint": 0.01},
                         {"distance": "far", "camera_distance": 1.25, "footprint": 0.0125},
                         {"texture": "T2", "distance": "far", "camera_distance": 2, "footprint": 0.02}])
    ds = importer.import_database(src, tmp_path / "o3")
    assert ds.ratio("T1", "near", "far") == pytest.approx(1.25) and ds.ratio("T2", "near", "far") == pytest.approx(2)
    assert ds.footprint("T2", "far") == pytest.approx(0.02)
    assert ds.manifest["config"]["distances_source"] == "distances.csv"


# ------------------------------------------------------------------ bad input
def _mutate_undecodable(src):
    (src / "T1/A/img_030.png").write_bytes(b"this is not a png")
    return r"index.csv line 3 \(T1/A/img_030.png\): .*img_030.png does not decode: not a PNG"


def _mutate_size(src):
    importer.write_png(src / "T2/B/img_060.png", np.zeros((6, 8, 3), np.uint8))
    return r"index.csv line \d+ \(T2/B/img_060.png\): image is 6×8 .* but .*T2/B/img_000.png\) is 6×7"


def _mutate_missing(src):
    (src / "T1/B/img_090.png").unlink()
    return r"index.csv line \d+ \(T1/B/img_090.png\): file not found"


def _mutate_duplicate(src):
    rows = read_rows(src)
    rows.append(dict(rows[1], path="T1/A/img_000.png", tilt_deg="390"))
    write_rows(src, rows)
    return r"index.csv line 26 \(T1/A/img_000.png\): duplicate of line 3: both are T1/A lit at elevation 55°, tilt 30°"


def _mutate_same_file(src):
    rows = read_rows(src)
    rows.append(dict(rows[1], tilt_deg="45"))
    write_rows(src, rows)
    return r"index.csv line 26 \(T1/A/img_030.png\): the same file is already named on line 3"


def _mutate_no_photometric(src):
    rows = [r for r in read_rows(src) if not (r["texture"] == "T2" and r["distance"] == "A" and r["tilt_deg"] == "180")]
    write_rows(src, rows)
    return r"index.csv lines 14-18: T2/A lacks a complete photometric set .* missing \[180\]°"


def _mutate_16_declared_8(src):
    importer.write_png(src / "T1/A/img_090.png", np.zeros((6, 7, 3), np.uint16))
    return r"index.csv line 4 \(T1/A/img_090.png\): .*img_090.png: the file has 16-bit samples but 8-bit was declared"


def _mutate_unknown_column(src):
    rows = read_rows(src)
    for r in rows:
        r["light"] = "x"
    write_rows(src, rows)
    return r"index.csv line 1: unknown column\(s\) \['light'\]"


def _mutate_missing_column(src):
    rows = read_rows(src)
    for r in rows:
        del r["elevation_deg"]
    write_rows(src, rows)
    return r"index.csv line 1: missing column\(s\) \['elevation_deg'\]"


@pytest.mark.parametrize("value,msg", [("0", "outside"), ("95", "outside"), ("nan", "not a finite"),
                                       ("", "is empty"), ("abc", "not a number")])
def test_bad_elevation(tmp_path, value, msg):
    src = tmp_path / "db"
    make_db(src, tilts=(0, 90, 180, 270))
    rows = read_rows(src)
    rows[2]["elevation_deg"] = value
    write_rows(src, rows)
    with pytest.raises(DatabaseError, match=rf"index.csv line 4: elevation_deg '{value}' is {msg}|"
                                            rf"index.csv line 4: elevation_deg is empty"):
        importer.import_database(src, tmp_path / "out")
    assert_nothing_written(tmp_path / "out")


def test_bad_tilt_nan(tmp_path):
    src = tmp_path / "db"
    make_db(src, tilts=(0, 90, 180, 270))
    rows = read_rows(src)
    rows[0]["tilt_deg"] = "nan"
    write_rows(src, rows)
    with pytest.raises(DatabaseError, match=r"index.csv line 2: tilt_deg 'nan' is not a finite number"):
        importer.import_database(src, tmp_path / "out")


def _mutate_bad_texture(src):
    rows = read_rows(src)
    rows[0]["texture"] = "../evil"
    write_rows(src, rows)
    return r"index.csv line 2: texture '../evil' is not a valid name"


def _mutate_group_conflict(src):
    rows = read_rows(src)
    rows[3]["group"] = "rough"
    write_rows(src, rows)
    return r"index.csv line 5: texture 'T1' has group 'rough' here but 'isotropic' on line 2"


def _mutate_empty(src):
    (src / "index.csv").write_text("texture,group,distance,elevation_deg,tilt_deg,path\n")
    return r"index.csv: has a header \(line 1\) but no rows"


def _mutate_empty_file(src):
    (src / "index.csv").write_text("\n# only a comment\n")
    return r"index.csv: empty \(no header row\)"


def _mutate_truncated(src):
    """Header fine, image data corrupt: found when the PNG is decoded (which validation does)."""
    p = src / "T2/B/img_090.png"
    data = bytearray(p.read_bytes())
    data[45:55] = b"\x00" * 10
    p.write_bytes(bytes(data))
    return r"index.csv line \d+ \(T2/B/img_090.png\): .*img_090.png does not decode"


def _mutate_unsupported(src):
    rows = read_rows(src)
    (src / "T1/A/x.gif").write_bytes(b"GIF89a")
    rows[0]["path"] = "T1/A/x.gif"
    write_rows(src, rows)
    return r"index.csv line 2 \(T1/A/x.gif\): .*unsupported image format '.gif'"


@pytest.mark.parametrize("mutate", [_mutate_undecodable, _mutate_size, _mutate_missing, _mutate_duplicate,
                                    _mutate_same_file, _mutate_no_photometric, _mutate_16_declared_8,
                                    _mutate_unknown_column, _mutate_missing_column, _mutate_bad_texture,
                                    _mutate_group_conflict, _mutate_empty, _mutate_empty_file, _mutate_truncated,
                                    _mutate_unsupported])
def test_bad_input_names_file_and_line_and_writes_nothing(tmp_path, mutate):
    src = tmp_path / "db"
    make_db(src, tilts=(0, 30, 90, 180, 270, 60))
    msg = mutate(src)
    out = tmp_path / "out"
    with pytest.raises(DatabaseError, match=msg):
        importer.import_database(src, out)
    assert_nothing_written(out)


def test_8bit_declared_16(tmp_path):
    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270))
    with pytest.raises(DatabaseError, match=r"line 2 \(T1/A/img_000.png\): .*8-bit samples but 16-bit was declared"):
        importer.import_database(src, tmp_path / "out", options=ImportOptions(bits=16))
    import tifffile

    tifffile.imwrite(src / "T1/A/img_000.tif", np.zeros((6, 7, 3), np.uint8), photometric="rgb")
    rows = read_rows(src)
    rows[0]["path"] = "T1/A/img_000.tif"
    write_rows(src, rows)
    importer.write_png(src / "T1/A/img_090.png", np.zeros((6, 7, 3), np.uint16))
    for k in (180, 270):
        importer.write_png(src / f"T1/A/img_{k:03d}.png", np.zeros((6, 7, 3), np.uint16))
    with pytest.raises(DatabaseError, match=r"line 2 \(T1/A/img_000.tif\): .*8-bit samples but 16-bit"):
        importer.import_database(src, tmp_path / "out", options=ImportOptions(bits=16))
    assert_nothing_written(tmp_path / "out")


def test_destination_rules(tmp_path):
    src, out = tmp_path / "db", tmp_path / "ds"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270))
    importer.import_database(src, out)
    first = json.loads((out / "manifest.json").read_text())
    with pytest.raises(DatabaseError, match="exists and is not empty"):
        importer.import_database(src, out)
    ds = importer.import_database(src, out, force=True)   # replaces a pbrtex dataset
    assert ds.manifest["files"] == first["files"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "precious.txt").write_text("keep")
    with pytest.raises(DatabaseError, match="not a pbrtex dataset"):
        importer.import_database(src, other, force=True)
    assert (other / "precious.txt").read_text() == "keep"
    with pytest.raises(DatabaseError, match="must not be, contain or lie inside the source"):
        importer.import_database(src, src / "inside")
    with pytest.raises(DatabaseError, match="must not be, contain or lie inside the source"):
        importer.import_database(src, tmp_path, force=True)
    # identical bytes for identical input
    a = {r["path"]: r["sha256"] for r in first["files"]}
    assert a == {r["path"]: r["sha256"] for r in ds.manifest["files"]}


def test_explicit_roles_and_photometric_elevation(tmp_path):
    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270, 30))
    rows = read_rows(src)
    rows += [dict(r, elevation_deg="35", path=r["path"].replace("img", "lo")) for r in rows[:4]]
    for r in rows[5:]:
        (src / r["path"]).write_bytes((src / r["path"].replace("lo", "img")).read_bytes())
    rows[4]["roles"] = "reference test"
    for r in rows[:4] + rows[5:]:
        r["roles"] = ""
    write_rows(src, rows)
    with pytest.raises(DatabaseError, match=r"T1/A has photometric tilts at elevations \[35, 55\]°"):
        importer.import_database(src, tmp_path / "o1")
    ds = importer.import_database(src, tmp_path / "o2", options=ImportOptions(photometric_elevation_deg=35))
    assert ds.images("T1", "A", "photometric") == [(35.0, 0.0), (35.0, 90.0), (35.0, 180.0), (35.0, 270.0)]
    assert ds.images("T1", "A", "reference") == [(55.0, 30.0)]
    rec = next(r for r in ds.manifest["files"] if r["tilt_deg"] == 30.0)
    assert rec["roles"] == ["reference", "test"]
    rows[0]["roles"] = "photometric best"
    write_rows(src, rows)
    with pytest.raises(DatabaseError, match=r"index.csv line 2: unknown role\(s\) \['best'\]"):
        importer.import_database(src, tmp_path / "o3")


# ------------------------------------------------------------------ mapping
def _thesis_named_db(root: Path, rng):
    """Files named as scenes/import_example/thesis_mapping.toml assumes."""
    made = {}
    for n in (1, 15):
        for k in (1, 2):
            for sub, tilts in (("photometric", (0, 90, 180, 270)), ("test", (0, 30, 90, 120, 180, 270, 345))):
                for t in tilts:
                    p = root / f"tex{n:02d}/dist{k}/{sub}/tex{n:02d}_{t}.png"
                    p.parent.mkdir(parents=True, exist_ok=True)
                    codes = rng.integers(0, 256, size=(4, 5, 3), dtype=np.uint8)
                    importer.write_png(p, codes)
                    made[p.relative_to(root).as_posix()] = codes
    return made


def test_example_mapping_builds_index_and_imports(tmp_path):
    example = Path(__file__).resolve().parents[1] / "scenes/import_example/thesis_mapping.toml"
    src = tmp_path / "thesis"
    made = _thesis_named_db(src, np.random.default_rng(0))
    rows = importer.make_index(src, example)
    by_path = {r["path"]: r for r in rows}
    # test captures at the photometric tilts are ignored; the rest are mapped
    assert "tex01/dist1/test/tex01_0.png" not in by_path
    r = by_path["tex15/dist2/test/tex15_345.png"]
    assert (r["texture"], r["group"], r["distance"], r["elevation_deg"], r["tilt_deg"]) == ("T15", "rough", "B", "55", "345")
    assert by_path["tex01/dist1/photometric/tex01_90.png"]["group"] == "isotropic"
    assert len(rows) == 2 * 2 * (4 + 3)
    importer.write_index(rows, tmp_path / "index_check.csv")
    ds = importer.import_database(src, tmp_path / "ds", mapping=example)
    assert ds.textures == ["T1", "T15"] and ds.distances("T15") == ["A", "B"]
    assert [t for _, t in ds.images("T1", "B", "test")] == [0, 30, 90, 120, 180, 270, 345]
    np.testing.assert_allclose(ds.image("T15", "B", 345),
                               importer.decode_values(made["tex15/dist2/test/tex15_345.png"], 8), rtol=1e-6)
    assert ds.manifest["config"]["mapping"]["values"]["distance"] == {"1": "A", "2": "B", "3": "C"}
    assert "mapping_sha256" in ds.manifest["config"]
    # an image file that matches no pattern
    importer.write_png(src / "tex01/dist1/stray.png", np.zeros((4, 5, 3), np.uint8))
    with pytest.raises(DatabaseError, match=r"thesis_mapping.toml: 1 image file\(s\) .* match no pattern: "
                                            r"\['tex01/dist1/stray.png'\]"):
        importer.import_database(src, tmp_path / "ds2", mapping=example)
    # index.csv and a mapping together
    (src / "tex01/dist1/stray.png").unlink()
    (src / "index.csv").write_text("x")
    with pytest.raises(DatabaseError, match="a mapping was given too"):
        importer.import_database(src, tmp_path / "ds3", mapping=example)


def test_mapping_errors_and_row_lines(tmp_path):
    src = tmp_path / "db"
    (src / "a").mkdir(parents=True)
    for t in (0, 90, 180):
        importer.write_png(src / f"a/T1_A_{t:03d}.png", np.zeros((3, 3), np.uint8))
    m = {"files": [{"pattern": "{_}/{texture}_{distance}_{tilt_deg}.png", "elevation_deg": 55}]}
    rows = importer.make_index(src, m)
    assert [r["tilt_deg"] for r in rows] == ["000", "090", "180"]
    # errors name the generated index's line (= line in the file --write-index writes)
    with pytest.raises(DatabaseError, match=r"<index from <mapping>> lines 2-4: T1/A lacks a complete photometric "
                                            r"set .* missing \[270\]°"):
        importer.import_database(src, tmp_path / "out", mapping=m)
    bad = [({"files": []}, "needs at least one"),
           ({"files": [{"pattern": "{texture}_{tilt_deg}.png"}]}, r"gives no \['distance', 'elevation_deg'\]"),
           ({"files": [{"pattern": "{colour}.png"}]}, r"unknown field \{colour\}"),
           ({"files": [{"pattern": "{texture.png"}]}, "unmatched"),
           ({"files": [{"pattern": "x", "tilt": 3}]}, r"unknown key\(s\) \['tilt'\]"),
           ({"files": [{"pattern": "{texture}"}], "colours": {}}, r"unknown key\(s\) \['colours'\]"),
           ({"files": [{"pattern": "{texture}_{distance}_{tilt_deg}", "elevation_deg": 55}],
             "groups": {"a": ["T1"], "b": ["T1"]}}, "in groups 'a' and 'b'")]
    for mp, msg in bad:
        with pytest.raises(DatabaseError, match=msg):
            importer.load_mapping(mp)
    (tmp_path / "bad.toml").write_text("files = [")
    with pytest.raises(DatabaseError, match=r"bad.toml: not valid TOML"):
        importer.load_mapping(tmp_path / "bad.toml")


# ------------------------------------------------------------------ export
def test_export_then_import_is_lossless_on_codes(tmp_path):
    src = tmp_path / "db"
    make_db(src, textures=("T1", "T2"), distances=("A", "B", "C"), tilts=(0, 90, 180, 270, 30, 60, 10))
    importer.write_csv(src / "lights.csv", ["tilt_deg", "x", "y", "z"], [{"tilt_deg": 30, "x": 0.5, "y": 0.3, "z": 0.81}])
    ds = importer.import_database(src, tmp_path / "ds")
    keep = lambda r: not (r["texture"] == "T2" and r["distance"] == "C") and r["tilt_deg"] != 60.0  # noqa: E731
    db2 = importer.export_database(ds, tmp_path / "db2", keep=keep)
    assert (db2 / "index.csv").is_file() and (db2 / "distances.csv").is_file() and (db2 / "lights.csv").is_file()
    ds2 = importer.import_database(db2, tmp_path / "ds2")
    assert ds2.distances("T2") == ["A", "B"] and ds2.distances("T1") == ["A", "B", "C"]
    assert ds2.ratio("T1", "A", "C") == pytest.approx(2.0)
    n = 0
    for r in ds2.manifest["files"]:
        t, d, tilt = r["texture"], r["distance"], r["tilt_deg"]
        assert np.array_equal(ds2.image(t, d, tilt), ds.image(t, d, tilt))   # 8-bit codes survive exactly
        assert r["roles"] == next(x["roles"] for x in ds.manifest["files"] if x["path"] == r["path"])
        n += 1
    assert n == 2 * 3 * 6 - 6
    np.testing.assert_allclose(ds2.light("T1", "B", 30), ds.light("T1", "B", 30), atol=1e-12)
    with pytest.raises(DatabaseError, match="exists and is not empty"):
        importer.export_database(ds, db2)
    with pytest.warns(UserWarning, match="clipped"):
        io.write_exr(tmp_path / "hot/hot.exr", {"RGB": np.full((2, 2, 3), 2.0)})
        ds3 = datasets.Dataset(root=tmp_path / "hot", manifest={"textures": {"T": {}}, "files": []})
        rec = {"path": "hot.exr", "kind": "image", "texture": "T", "distance": "A", "camera_distance": 1.0,
               "elevation_deg": 55.0, "tilt_deg": 0.0, "roles": ["photometric"]}
        ds3.manifest["files"] = [rec]
        importer.export_database(ds3, tmp_path / "db3")


def test_export_16bit_tiff(tmp_path):
    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270), bits=16, fmt="tif")
    ds = importer.import_database(src, tmp_path / "ds", options=ImportOptions(bits=16))
    db2 = importer.export_database(ds, tmp_path / "db2", bits=16, fmt="tiff", gamma="linear")
    ds2 = importer.import_database(db2, tmp_path / "ds2", options=ImportOptions(bits=16, gamma="linear"))
    for _, t in ds.images("T1", "A"):
        np.testing.assert_allclose(ds2.image("T1", "A", t), ds.image("T1", "A", t), atol=0.5 / 65535 + 1e-7)


# ------------------------------------------------------------------ CLI
def test_cli_import(tmp_path):
    from click.testing import CliRunner

    from pbrtex.cli import main

    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A", "B"), tilts=(0, 90, 180, 270, 30))
    runner = CliRunner()
    res = runner.invoke(main, ["import", str(src), "--dry-run", "--distances", "A=1,B=2"])
    assert res.exit_code == 0, res.output
    assert "10 images of 1 textures at distances A (1), B (2)" in res.stderr
    res = runner.invoke(main, ["import", str(src), "--out", str(tmp_path / "ds"), "--distances", "A=1,B=2",
                               "--write-index", str(tmp_path / "idx.csv")])
    assert res.exit_code == 0, res.output
    ds = datasets.load(tmp_path / "ds")
    assert ds.ratio("T1", "A", "B") == 2.0 and ds.manifest["config"]["distances_source"] == "option"
    import csv

    with open(tmp_path / "idx.csv") as f:
        written = [(r["texture"], r["distance"], float(r["tilt_deg"]), r["path"]) for r in csv.DictReader(f)]
    assert written == [(r["texture"], r["distance"], float(r["tilt_deg"]), r["path"]) for r in read_rows(src)]
    (src / "T1/B/img_030.png").unlink()
    res = runner.invoke(main, ["import", str(src), "--out", str(tmp_path / "ds2")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pbrtex: error: ") and "index.csv line" in lines[0] \
        and "T1/B/img_030.png" in lines[0] and "file not found" in lines[0]
    assert not (tmp_path / "ds2").exists()
    res = runner.invoke(main, ["import", str(src)])
    assert res.exit_code == 2 and "--out" in res.output
    res = runner.invoke(main, ["import", str(src), "--dry-run", "--gamma", "banana"])
    assert res.exit_code == 2 and "gamma" in res.stderr


def test_failure_while_decoding_leaves_no_folders(tmp_path):
    """A corrupt image found after validation: the staging folder and new parent folders are removed."""
    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270))
    plan = importer.plan_import(src)  # validation decodes PNGs: corrupt the file after it
    _mutate_truncated_at(src / "T1/A/img_180.png")
    out = tmp_path / "new" / "deeper" / "ds"
    with pytest.raises(DatabaseError, match=r"index.csv line 4 \(T1/A/img_180.png\): .* does not decode"):
        importer.write_plan(plan, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db"]


def _mutate_truncated_at(p: Path):
    data = bytearray(p.read_bytes())
    data[45:55] = b"\x00" * 10
    p.write_bytes(bytes(data))


def test_cli_export_command(tmp_path):
    from click.testing import CliRunner

    from pbrtex.cli_import import export

    src = tmp_path / "db"
    make_db(src, textures=("T1",), distances=("A",), tilts=(0, 90, 180, 270))
    importer.import_database(src, tmp_path / "ds")
    res = CliRunner().invoke(export, [str(tmp_path / "ds"), "--out", str(tmp_path / "db2"), "--bits", "16",
                                      "--format", "tiff"])
    assert res.exit_code == 0, res.output
    ds2 = importer.import_database(tmp_path / "db2", tmp_path / "ds2", options=ImportOptions(bits=16))
    assert len(ds2.images("T1", "A", "photometric")) == 4
