"""Upload fields ``bbox`` and ``resample_m`` through the real API and its isolated reader: the
stored terrain is the window (the same grid an in-process read gives), its record says which
window it came from, and each refusal is a 422 problem naming the field, nothing stored."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import assert_problem, upload

from frame_helpers import UTM_ORIGIN_M, utm_dem
from roverpath.terrain import read_dem

OX, OY = UTM_ORIGIN_M  # the lower-left cell centre; cells of 0.25 m, 40 × 40
BBOX = (OX + 0.875, OY + 1.875, OX + 8.875, OY + 7.875)


@pytest.fixture(scope="module")
def dem(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return utm_dem(tmp_path_factory.mktemp("window"))


@pytest.fixture()
def unchanged(stack: Any) -> Iterator[None]:
    before = stack.store.fingerprint()
    yield
    assert stack.store.fingerprint() == before, "a refused request changed the store"


def test_upload_with_bbox_and_resample_stores_the_window(http: httpx.Client, dem: Path) -> None:
    fields = {"bbox": ",".join(repr(v) for v in BBOX), "resample_m": "0.5"}
    r = upload(http, "utm.tif", dem.read_bytes(), fields)
    assert r.status_code == 201, r.text
    record = r.json()
    expected = read_dem(dem, bbox=BBOX, resample_m=0.5)
    assert (record["rows"], record["cols"]) == expected.shape == (12, 16)
    assert record["resolution_m"] == 0.5
    assert record["origin_m"] == list(expected.origin_m) == [OX + 1.125, OY + 2.125]
    assert record["source"] == {
        "bbox": list(BBOX),
        "bbox_frame": "map",
        "window_rc": [8, 4, 24, 32],
        "resample_m": 0.5,
        "resampling": "average",
        "source_shape": [40, 40],
        "source_resolution_m": 0.25,
    }
    assert http.get(f"/api/v1/terrains/{record['id']}").json()["source"] == record["source"]
    stored = http.get(f"/api/v1/terrains/{record['id']}/elevation").json()["elevation_m"]
    np.testing.assert_allclose(np.array(stored, dtype=float), expected.elevation_m, atol=1e-6)


def test_upload_without_a_window_has_no_source(http: httpx.Client, dem: Path) -> None:
    r = upload(http, "utm.tif", dem.read_bytes())
    assert r.status_code == 201, r.text
    assert r.json()["source"] is None


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"bbox": f"{OX - 100},{OY},{OX + 5},{OY + 5}"}, "not inside the raster"),
        ({"bbox": f"{OX + 5},{OY},{OX + 1},{OY + 5}"}, "empty or inverted"),
        ({"bbox": f"{OX},{OY},{OX + 0.3},{OY + 5}"}, "at least 3×3"),
        ({"bbox": "1,2,3"}, "four numbers"),
        ({"bbox": f"{OX},{OY},inf,{OY + 5}"}, "finite"),
        ({"resample_m": "0.1"}, "finer than the file's cells"),
        ({"resample_m": "5"}, "at least 3×3"),
    ],
)
def test_window_refusals_are_422_and_store_nothing(
    http: httpx.Client, dem: Path, unchanged: None, fields: dict[str, str], words: str
) -> None:
    r = upload(http, "utm.tif", dem.read_bytes(), fields)
    assert_problem(r, 422, mentions=words)


def test_non_finite_resample_is_422(http: httpx.Client, dem: Path, unchanged: None) -> None:
    r = upload(http, "utm.tif", dem.read_bytes(), {"resample_m": "nan"})
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
