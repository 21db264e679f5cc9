"""pbrtex as an installed package: its data files travel with it.

The default rig and the texture catalogue are package data
(``pbrtex/data/*.toml``, read through :mod:`importlib.resources`); the files
under ``scenes/`` are byte-identical copies for users to read and copy.  The
``install`` test builds a wheel of a copy of the source (so the checkout's
``scenes/`` cannot be found), installs it into a fresh virtual environment and
uses it from another folder.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import tomllib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA_FILES = tuple(sorted(p.name for p in (ROOT / "pbrtex" / "data").glob("*.toml")))


def test_every_packaged_data_file_has_its_scenes_copy():
    assert {"default.toml", "thesis.toml", "textures.toml"} <= set(DATA_FILES)
    assert set(DATA_FILES) <= {p.name for p in (ROOT / "scenes").glob("*.toml")}


@pytest.mark.parametrize("name", DATA_FILES)
def test_scenes_copies_are_the_packaged_data(name):
    """scenes/<name> is a copy of the package's data: edit pbrtex/data/<name> and copy it."""
    packaged = ROOT / "pbrtex" / "data" / name
    assert packaged.is_file()
    assert (ROOT / "scenes" / name).read_bytes() == packaged.read_bytes(), (
        f"scenes/{name} differs from pbrtex/data/{name} (the original): copy pbrtex/data/{name} to scenes/")


def test_defaults_are_read_from_the_package():
    from pbrtex import rig, textures

    assert rig.default_rig_path() == ROOT / "pbrtex" / "data" / "default.toml"
    assert textures.default_catalogue_path() == ROOT / "pbrtex" / "data" / "textures.toml"


@pytest.mark.install
def test_installed_package_finds_its_default_rig_and_catalogue_from_any_folder(tmp_path):
    import setuptools

    if tuple(int(x) for x in setuptools.__version__.split(".")[:2]) < (70, 1):
        pytest.fail(f"setuptools {setuptools.__version__} cannot build a wheel offline (needs >= 70.1, "
                    "the 'test' extra of pyproject.toml)")
    src = tmp_path / "src"
    shutil.copytree(ROOT / "pbrtex", src / "pbrtex", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / f, src / f)
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(env_dir)],
                   check=True, capture_output=True, timeout=120)
    py = env_dir / "bin" / "python"
    # the dependencies (and pip, setuptools) are those of the running interpreter, which may itself be
    # a venv whose packages --system-site-packages does not reach: list its site-packages behind the
    # new environment's own (where pbrtex gets installed)
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                             check=True, capture_output=True, text=True).stdout.strip()
    Path(purelib, "zz_parent_site.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    inst = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           "--disable-pip-version-check", "--no-index", str(src)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert inst.returncode == 0, inst.stdout + inst.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.rmtree(src)                      # nothing of the source tree is left to find

    helped = subprocess.run([str(env_dir / "bin" / "pbrtex"), "render", "--help"], capture_output=True, text=True,
                            timeout=120, env=env, cwd=elsewhere)
    assert helped.returncode == 0, helped.stderr
    assert "Usage: pbrtex render [OPTIONS] [RIG]" in helped.stdout

    check = ("import pbrtex, pbrtex.rig as r, pbrtex.textures as t\n"
             "print(pbrtex.__file__)\n"
             "print(r.default_rig_path())\n"
             "rig = r.load_rig()\n"
             "print(rig.name, ','.join(rig.textures), len(t.catalogue()))\n")
    out = subprocess.run([str(py), "-c", check], capture_output=True, text=True, timeout=120, env=env,
                         cwd=elsewhere)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert Path(lines[0]).resolve().is_relative_to(env_dir.resolve())          # the installed copy ran
    assert Path(lines[1]).read_bytes() == (ROOT / "scenes" / "default.toml").read_bytes()
    n_source = len(tomllib.loads((ROOT / "pbrtex" / "data" / "textures.toml").read_text()))
    assert lines[2] == f"default T1,T5,T11,T14,T15,T20 {n_source}"

    # `pbrtex render` without RIG loads the packaged default rig (a bad override shows its path)
    bad = subprocess.run([str(env_dir / "bin" / "pbrtex"), "render", "--out", "x", "--textures", "T99"],
                         capture_output=True, text=True, timeout=120, env=env, cwd=elsewhere)
    assert bad.returncode == 2 and bad.stderr.startswith("pbrtex: error: ")
    assert "T99" in bad.stderr and not (elsewhere / "x").exists()
