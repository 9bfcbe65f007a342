"""Seeded damaged DEM files for the fuzz tests: (case name, file name, bytes, form fields).

Every case starts from a valid file of one upload format and breaks it: truncated at several
points, wrong magic bytes, huge declared dimensions, NaN-only grids, wrong dtypes, flipped
bytes, random bytes. The same seed gives the same cases, so a failure names a case that can be
replayed (``cases(seed)``).
"""

from __future__ import annotations

import io
import random
import struct
import tempfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import rasterio
from numpy.typing import NDArray
from PIL import Image
from rasterio.transform import Affine

from roverpath.terrain import make_terrain, write_dem

SEED = 20240917
ROWS, COLS = 24, 20
RES = {"resolution_m": "0.5"}
Case = tuple[str, str, bytes, dict[str, str]]


def grid(rng: np.random.Generator) -> NDArray[np.float64]:
    return np.cumsum(rng.normal(0.0, 0.05, (ROWS, COLS)), axis=1)


def npy(z: NDArray[np.generic] | NDArray[np.float64]) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, z, allow_pickle=False)
    return buffer.getvalue()


def geotiff(z: NDArray[np.float64]) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dem.tif"
        if np.isfinite(z).any():
            write_dem(make_terrain(z, 0.5, "geotiff"), path)
        else:  # write_dem refuses an all-nodata terrain: write the raster by hand
            _raster(path, z, "GTiff", nodata=float("nan"))
        return path.read_bytes()


def _raster(path: Path, z: NDArray[np.float64], driver: str, **extra: object) -> None:
    profile = {
        "driver": driver,
        "height": z.shape[0],
        "width": z.shape[1],
        "count": 1,
        "dtype": "float32",
        "transform": Affine(0.5, 0, 0, 0, -0.5, z.shape[0] * 0.5),
        **extra,
    }
    with rasterio.open(path, "w", **profile) as dataset:
        dataset.write(z.astype(np.float32), 1)


def asc(z: NDArray[np.float64], rows: int = ROWS, cols: int = COLS) -> bytes:
    header = f"ncols {cols}\nnrows {rows}\nxllcenter 0\nyllcenter 0\ncellsize 0.5\n"
    body = "\n".join(" ".join(f"{v:.4f}" for v in row) for row in np.nan_to_num(z, nan=-9999))
    return (header + "NODATA_value -9999\n" + body + "\n").encode()


def csv(z: NDArray[np.float64]) -> bytes:
    return ("\n".join(",".join(f"{v:.4f}" for v in row) for row in z) + "\n").encode()


def png16(z: NDArray[np.float64]) -> bytes:
    levels = np.rint((z - np.nanmin(z)) / 0.001).astype(np.uint16)
    buffer = io.BytesIO()
    Image.fromarray(levels).save(buffer, format="PNG")
    return buffer.getvalue()


def pds3(z: NDArray[np.float64], lines: int = ROWS, samples: int = COLS) -> bytes:
    label = (
        "PDS_VERSION_ID = PDS3\nRECORD_TYPE = UNDEFINED\n^IMAGE = 2049 <BYTES>\n"
        f"OBJECT = IMAGE\n  LINES = {lines}\n  LINE_SAMPLES = {samples}\n"
        "  SAMPLE_TYPE = PC_REAL\n  SAMPLE_BITS = 32\n  BANDS = 1\n"
        "  MISSING_CONSTANT = -9999.0\nEND_OBJECT = IMAGE\nEND\n"
    )
    pixels = np.nan_to_num(z, nan=-9999.0).astype("<f4").tobytes()
    return label.encode().ljust(2048, b" ") + pixels


def isis3(z: NDArray[np.float64]) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dem.cub"
        _raster(path, z, "ISIS3")
        return path.read_bytes()


def png_with_size(data: bytes, width: int, height: int) -> bytes:
    """The PNG with its IHDR claiming another size (CRC fixed, so only the size is wrong)."""
    start = 8 + 8  # signature, then the IHDR chunk's length and type
    ihdr = bytearray(data[start : start + 13])
    ihdr[0:8] = struct.pack(">II", width, height)
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + bytes(ihdr)) & 0xFFFFFFFF)
    return data[:start] + bytes(ihdr) + crc + data[start + 17 :]


def tiff_with_size(data: bytes, width: int, height: int) -> bytes:
    """The (little-endian, classic) TIFF with ImageWidth/ImageLength set to a huge size."""
    out = bytearray(data)
    assert out[:4] == b"II*\x00"
    (ifd,) = struct.unpack_from("<I", out, 4)
    (count,) = struct.unpack_from("<H", out, ifd)
    for i in range(count):
        at = ifd + 2 + 12 * i
        tag, _kind = struct.unpack_from("<HH", out, at)
        if tag in (256, 257):
            struct.pack_into("<HHII", out, at, tag, 4, 1, width if tag == 256 else height)
    return bytes(out)


def npy_with_shape(rows: int, cols: int) -> bytes:
    """A .npy header declaring ``rows × cols`` float64 with only a few values behind it."""
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}"
    header = header.ljust(118) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + b"\0" * 64


def valid_files(rng: np.random.Generator) -> dict[str, tuple[str, bytes, dict[str, str]]]:
    z = grid(rng)
    return {
        "geotiff": ("dem.tif", geotiff(z), {}),
        "npy": ("dem.npy", npy(z), RES),
        "asc": ("dem.asc", asc(z), {}),
        "csv": ("dem.csv", csv(z), RES),
        "png": ("dem.png", png16(z), {**RES, "z_scale_m": "0.001"}),
        "pds3": ("dem.img", pds3(z), RES),
        "isis3": ("dem.cub", isis3(z), RES),
    }


def cases(seed: int = SEED, *, per_format: int = 6) -> Iterator[Case]:
    """Every damaged file, in a fixed order for one seed."""
    pick = random.Random(seed)
    rng = np.random.default_rng(seed)
    files = valid_files(rng)
    magics = [b"\x89PNG", b"II*\x00", b"\x93NUMPY", b"GIF8", b"%PDF", b"\x00\x00\x00\x00"]
    for fmt, (name, data, fields) in files.items():
        cuts = {0, 1, 4, 8, 16, len(data) // 2, len(data) - 1}
        cuts |= {pick.randrange(1, len(data)) for _ in range(per_format)}
        for cut in sorted(cuts):
            yield f"{fmt}-truncated-{cut}", name, data[:cut], fields
        for magic in magics:
            yield f"{fmt}-magic-{magic[:4]!r}", name, magic + data[len(magic) :], fields
        for i in range(per_format):
            flipped = bytearray(data)
            for _ in range(1 + i):
                at = pick.randrange(len(flipped))
                flipped[at] ^= 1 << pick.randrange(8)
            yield f"{fmt}-flipped-{i}", name, bytes(flipped), fields
        noise = pick.randbytes(pick.randrange(1, 4096))
        yield f"{fmt}-random-bytes", name, noise, fields
    # huge declared dimensions: refused from the header, never allocated
    huge = 1_000_000
    yield "npy-huge-shape", "dem.npy", npy_with_shape(huge, huge), RES
    yield "asc-huge-header", "dem.asc", asc(grid(rng), rows=huge, cols=huge), {}
    yield (
        "png-huge-ihdr",
        "dem.png",
        png_with_size(files["png"][1], 65535, 65535),
        {
            **RES,
            "z_scale_m": "0.001",
        },
    )
    yield "tiff-huge-ifd", "dem.tif", tiff_with_size(files["geotiff"][1], huge, huge), {}
    yield "pds3-huge-label", "dem.img", pds3(grid(rng), lines=huge, samples=huge), RES
    # NaN only, in every format that can hold NaN
    nan = np.full((ROWS, COLS), np.nan)
    yield "npy-nan-only", "dem.npy", npy(nan), RES
    yield "geotiff-nan-only", "dem.tif", geotiff(nan), {}
    yield "asc-nodata-only", "dem.asc", asc(nan), {}
    yield "csv-nan-only", "dem.csv", ("\n".join(["nan,nan,nan,nan"] * 8) + "\n").encode(), RES
    yield "pds3-missing-only", "dem.img", pds3(nan), RES
    yield "npy-inf", "dem.npy", npy(np.full((ROWS, COLS), np.inf)), RES
    # wrong dtypes and shapes
    z = grid(rng)
    for label, array in [
        ("int8", z.astype(np.int8)),
        ("bool", z > 0),
        ("complex", z.astype(np.complex128)),
        ("float16", z.astype(np.float16)),
        ("strings", z.astype("U8")),
        ("bytes", z.astype("S8")),
        ("datetime", np.zeros((ROWS, COLS), dtype="datetime64[s]")),
        ("structured", np.zeros((ROWS, COLS), dtype=[("a", "<f8"), ("b", "<i4")])),
        ("3d", np.stack([z, z])),
        ("1d", z.ravel()),
        ("0d", np.array(1.5)),
        ("empty", np.zeros((0, COLS))),
        ("one-row", z[:1]),
    ]:
        yield f"npy-dtype-{label}", "dem.npy", npy(array), RES
    yield "npy-pickled-object", "dem.npy", _pickled_npy(), RES
    for i in range(per_format):
        suffix = pick.choice([".tif", ".npy", ".asc", ".csv", ".png", ".img", ".cub", ".bin", ""])
        yield f"random-{i}{suffix}", f"file{suffix}", pick.randbytes(pick.randrange(0, 2048)), {}


def _pickled_npy() -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.array([{"x": 1}, None], dtype=object), allow_pickle=True)
    return buffer.getvalue()
