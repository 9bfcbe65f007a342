"""Seeded DEM-file fuzzing of the readers: every damaged file is a clean InputError or a valid
terrain, never another exception (dem_cases.py makes the files)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dem_cases import SEED, cases

from roverpath.errors import InputError, TerrainTooLargeError
from roverpath.terrain import Terrain, read_dem_bytes
from roverpath.terrain.model import MIN_SIDE_CELLS

MAX_CELLS = 1_000_000
CASES = list(cases(SEED))


def test_the_cases_cover_every_kind_of_damage() -> None:
    names = [name for name, *_ in CASES]
    for kind in ("truncated", "magic", "flipped", "random-bytes", "huge", "nan-only", "dtype"):
        assert any(kind in n for n in names), kind
    assert len(names) == len(set(names)) and len(names) > 150
    assert [n for n, *_ in cases(SEED)] == names  # the same seed, the same cases


@pytest.mark.parametrize(("case", "name", "data", "fields"), CASES, ids=[c[0] for c in CASES])
def test_a_damaged_file_is_refused_cleanly_or_reads_as_a_valid_terrain(
    case: str, name: str, data: bytes, fields: dict[str, str]
) -> None:
    options = {k: float(v) for k, v in fields.items()}
    try:
        terrain = read_dem_bytes(data, name, max_cells=MAX_CELLS, **options)
    except InputError as exc:
        assert 400 <= exc.status < 500
        assert str(exc).rstrip().endswith("."), str(exc)
        if "huge" in case:
            assert isinstance(exc, TerrainTooLargeError), (case, str(exc))
        return
    # it read: then it is a terrain one can plan on
    assert "huge" not in case and "nan-only" not in case and "missing-only" not in case, case
    assert isinstance(terrain, Terrain)
    z = np.asarray(terrain.elevation_m)
    assert z.ndim == 2 and min(z.shape) >= MIN_SIDE_CELLS and z.size <= MAX_CELLS
    assert np.isfinite(z).any()
    assert math.isfinite(terrain.resolution_m) and terrain.resolution_m > 0
