import json

import pytest

from pbrtex import datasets


def _write(root, manifest):
    root.mkdir(parents=True, exist_ok=True)
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def _rec(texture, distance="A"):
    return {"path": f"{texture}/{distance}/images/e055_t000.exr", "kind": "image", "texture": texture,
            "distance": distance, "camera_distance": 1.0, "elevation_deg": 55.0, "tilt_deg": 0.0,
            "roles": ["photometric"]}


def test_textures_in_natural_order(tmp_path):
    ids = ["T10", "T2", "T1", "T25"]
    ds = datasets.load(_write(tmp_path / "d", {"format": datasets.FORMAT, "textures": {t: {} for t in ids},
                                                "files": [_rec(t) for t in ids]}))
    assert ds.textures == ["T1", "T2", "T10", "T25"]


@pytest.mark.parametrize("manifest, words", [
    (None, "no manifest.json"),
    ({"format": "other"}, "format must be"),
    ({"format": datasets.FORMAT, "files": []}, "lists no files"),
    ({"format": datasets.FORMAT, "files": [{"path": "x"}]}, "lacks 'kind'"),
    ({"format": datasets.FORMAT, "files": ["x"]}, "not a JSON object"),
    ({"format": datasets.FORMAT, "textures": ["T1"], "files": [_rec("T1")]}, "must be a mapping"),
    ({"format": datasets.FORMAT, "files": [{**_rec("T1"), "elevation_deg": None}]}, "'elevation_deg' must be a number"),
    ({"format": datasets.FORMAT, "files": [{k: v for k, v in _rec("T1").items() if k != "camera_distance"}]},
     "'camera_distance' must be a number"),
    ({"format": datasets.FORMAT, "files": [_rec("T1"), {"path": "T1/A/flat/e055_t000.exr", "kind": "flat",
                                                         "texture": "T1", "distance": "A", "elevation_deg": 55.0}]},
     "'tilt_deg' must be a number"),
    ({"format": datasets.FORMAT, "files": [_rec("T1"), {"path": "T1/A/truth/specular_e055_t000.exr", "kind": "truth",
                                                         "name": "specular", "texture": "T1", "distance": "A"}]},
     "'elevation_deg' must be a number"),
])
def test_load_rejects_what_is_not_a_dataset(tmp_path, manifest, words):
    root = tmp_path / "d"
    root.mkdir()
    if manifest is not None:
        _write(root, manifest)
    with pytest.raises(datasets.DatasetError, match=words):
        datasets.load(root)


def test_per_light_paths():
    import math

    e, t = math.radians(55.0), math.radians(30.0)
    for name in datasets.PER_LIGHT_TRUTH:
        assert datasets.truth_relpath("T1", "A", name, e, t) == f"T1/A/truth/{name}_e055_t030.exr"
        with pytest.raises(ValueError, match=name):
            datasets.truth_relpath("T1", "A", name)
    assert datasets.flat_relpath("T1", "B", e, t) == "T1/B/flat/e055_t030.exr"


def test_load_rejects_corrupt_manifest(tmp_path):
    root = tmp_path / "d"
    root.mkdir()
    (root / "manifest.json").write_text("{not json")
    with pytest.raises(datasets.DatasetError, match="not valid JSON"):
        datasets.load(root)
