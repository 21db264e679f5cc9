"""Image files of a real-format database: headers, decoding, PNG writing.

PNG (libpng through ``imagecodecs``), TIFF (``tifffile``), EXR
(:mod:`pbrtex.io`), JPEG and BMP (Pillow).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import io

__all__ = ["ImageInfo", "IMAGE_EXTENSIONS", "probe_image", "read_image", "write_png"]

#: Image file extensions and the decoder of each.
IMAGE_EXTENSIONS: dict[str, str] = {".png": "png", ".tif": "tiff", ".tiff": "tiff", ".exr": "exr",
                                    ".jpg": "pillow", ".jpeg": "pillow", ".bmp": "pillow"}


@dataclass(frozen=True)
class ImageInfo:
    """What a file's header says.

    Attributes
    ----------
    shape : (int, int)
        ``(H, W)``.
    channels : int
        Channels stored (1 grey, 2 grey+alpha, 3 RGB, 4 RGBA).
    bits : int or None
        8 or 16 for integer samples, None for floating point (linear) data.
    kind : str
        ``png``, ``tiff``, ``exr`` or ``pillow`` (JPEG, BMP).
    """

    shape: tuple[int, int]
    channels: int
    bits: int | None
    kind: str


def _decode_png(path: Path) -> NDArray[np.unsignedinteger]:
    """All samples of a PNG file, as stored: ``(H, W)`` or ``(H, W, C)``, uint8 or uint16.

    Decoded by libpng (``imagecodecs.png_decode``; Pillow reduces 16-bit
    colour PNGs to 8 bits).  Grey of 1, 2 or 4 bits is expanded to 8-bit codes
    ``0..255``, palette images to RGB (RGBA with a transparency chunk), and a
    transparency chunk on grey or RGB becomes an alpha channel.
    """
    import imagecodecs

    data = path.read_bytes()
    if not imagecodecs.png_check(data):
        raise ValueError("not a PNG file (bad signature)")
    try:
        a = imagecodecs.png_decode(data)
    except Exception as exc:  # imagecodecs.PngError (a RuntimeError) and others
        raise ValueError(f"corrupt PNG ({exc})") from None
    if a.dtype not in (np.uint8, np.uint16) or a.ndim not in (2, 3) or 0 in a.shape:
        raise ValueError(f"PNG decoded to an unsupported array ({a.dtype}, shape {a.shape})")
    return a


def _png_info(a: NDArray[np.unsignedinteger]) -> ImageInfo:
    return ImageInfo(a.shape[:2], 1 if a.ndim == 2 else a.shape[2], 8 if a.dtype == np.uint8 else 16, "png")


def write_png(path: str | os.PathLike[str], codes: ArrayLike) -> None:
    """Write an 8- or 16-bit grey or RGB(A) PNG (libpng, zlib level 6), atomically.

    Parameters
    ----------
    path : path-like
    codes : array_like of uint8 or uint16, shape ``(H, W)`` or ``(H, W, C)``, C in 1..4
        The bit depth follows the dtype; C = 2 is grey + alpha.
    """
    import imagecodecs

    a = np.asarray(codes)
    if a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"codes: expected uint8 or uint16, got {a.dtype}")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4) or 0 in a.shape[:2]:
        raise ValueError(f"codes: expected (H, W[, 1..4]), got shape {np.shape(codes)}")
    data = imagecodecs.png_encode(np.ascontiguousarray(a[:, :, 0] if a.shape[2] == 1 else a), level=6)
    with io.atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _kind(path: Path) -> str:
    k = IMAGE_EXTENSIONS.get(path.suffix.lower())
    if k is None:
        raise ValueError(f"unsupported image format {path.suffix!r}; use PNG, TIFF, EXR (or JPEG/BMP)")
    return k


_PIL_MODES = {"L": 1, "LA": 2, "RGB": 3, "RGBA": 4, "P": 3, "PA": 4}


def probe_image(path: str | os.PathLike[str]) -> ImageInfo:
    """Read an image file's header: size, channels, bit depth.

    TIFF, JPEG and BMP files are read only as far as their headers; PNG and EXR
    files are decoded whole (their libraries read no header alone; a PNG's
    channels and bit depth are those of the decoded samples, see
    :func:`read_image`).

    Parameters
    ----------
    path : path-like
        PNG, TIFF, EXR, JPEG or BMP file (by extension).

    Raises
    ------
    ValueError
        If the file is not a readable image of a supported kind.
    """
    path = Path(path)
    kind = _kind(path)
    if kind == "png":  # no header-only reader in the library: decode
        return _png_info(_decode_png(path))
    if kind == "tiff":
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                s = tif.series[0]
                shape, axes, dtype = tuple(s.shape), s.axes, np.dtype(s.dtype)
        except Exception as exc:
            raise ValueError(f"not a readable TIFF ({exc})") from None
        return ImageInfo(*_tiff_layout(shape, axes), _dtype_bits(dtype), kind)  # type: ignore[misc]
    if kind == "exr":
        ch = io.read_exr_channels(path)
        arr = _exr_rgb(ch)
        return ImageInfo(arr.shape[:2], arr.shape[2], None, kind)
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            mode, (w, h) = im.mode, im.size
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"not a readable image ({exc})") from None
    if mode not in _PIL_MODES:
        raise ValueError(f"image mode {mode!r} is not supported (8-bit grey/RGB only)")
    return ImageInfo((h, w), _PIL_MODES[mode], 8, kind)


def _tiff_layout(shape: tuple[int, ...], axes: str) -> tuple[tuple[int, int], int]:
    if axes == "YX":
        return (shape[0], shape[1]), 1
    if axes == "YXS" and shape[2] in (1, 2, 3, 4):
        return (shape[0], shape[1]), shape[2]
    if axes == "SYX" and shape[0] in (1, 2, 3, 4):
        return (shape[1], shape[2]), shape[0]
    raise ValueError(f"TIFF layout {axes} {shape} is not a single grey/RGB image")


def _dtype_bits(dtype: np.dtype) -> int | None:
    if dtype == np.uint8:
        return 8
    if dtype == np.uint16:
        return 16
    if np.issubdtype(dtype, np.floating):
        return None
    raise ValueError(f"sample type {dtype} is not supported (uint8, uint16 or float)")


def _exr_rgb(ch: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
    if all(k in ch for k in "RGB"):
        return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1)
    if "Y" in ch:
        return ch["Y"][:, :, None]
    raise ValueError(f"EXR has no R, G, B or Y channels (has {sorted(ch)})")


def _decode_other(path: Path, info: ImageInfo) -> NDArray[Any]:
    """Samples of a TIFF, EXR or Pillow-read file: ``(H, W)`` or ``(H, W, C)``."""
    if info.kind == "tiff":
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                s = tif.series[0]
                a = np.asarray(s.asarray())
                axes = s.axes
        except Exception as exc:
            raise ValueError(f"TIFF does not decode ({exc})") from None
        if axes == "SYX":
            a = np.moveaxis(a, 0, -1)
    elif info.kind == "exr":
        a = _exr_rgb(io.read_exr_channels(path))
    else:
        from PIL import Image

        try:
            with Image.open(path) as im:
                im.load()
                if im.mode in ("P", "PA"):
                    im = im.convert("RGBA" if im.mode == "PA" or "transparency" in im.info else "RGB")
                a = np.asarray(im)
        except Exception as exc:
            raise ValueError(f"image does not decode ({exc})") from None
        if a.dtype != np.uint8:
            raise ValueError(f"expected 8-bit samples, decoder gave {a.dtype}")
    return a


def read_image(path: str | os.PathLike[str]) -> tuple[NDArray[Any], ImageInfo]:
    """Read an image's samples as ``(H, W, 3)``: grey replicated, alpha dropped.

    PNGs are decoded by libpng (``imagecodecs``): 8- and 16-bit grey, grey +
    alpha, RGB and RGBA exactly, interlaced or not; 1/2/4-bit grey as 8-bit
    codes ``0..255``; palette images as 8-bit RGB.

    Returns
    -------
    samples : ndarray, shape ``(H, W, 3)``
        uint8 / uint16 codes, or float32 linear values (EXR, float TIFF).
    info : ImageInfo
        As :func:`probe_image`.

    Raises
    ------
    ValueError
        If the file does not decode.
    """
    path = Path(path)
    if _kind(path) == "png":  # decoded once (the probe of a PNG decodes it too)
        a = _decode_png(path)
        info = _png_info(a)
    else:
        info = probe_image(path)
        a = _decode_other(path, info)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[:2] != info.shape:
        raise ValueError(f"decoded size {a.shape[:2]} differs from the header's {info.shape}")
    c = a.shape[2]
    if c in (1, 2):
        a = np.repeat(a[:, :, :1], 3, axis=2)
    elif c == 4:
        a = a[:, :, :3]
    if info.bits is None:
        a = a.astype(np.float32)
    return np.ascontiguousarray(a), info

