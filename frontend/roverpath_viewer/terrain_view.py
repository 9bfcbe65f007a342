"""The terrain as the viewer shows it: a decimated, coloured triangle mesh over the grid.

The viewer reads the elevation as ``.npy`` (``GET /terrains/{id}/elevation?format=npy``) with
``max_side`` = :data:`MAX_FETCH_SIDE`: the DEM itself up to that many cells a side, beyond it
the API's block means of k × k cells (``terrain/decimate.py`` in the backend). That grid is the
viewer's analysis grid: the slope and roughness layers, the height under a click and the
draping of the paths are all computed on it. The mesh sent to the browser is decimated further,
to at most :data:`MAX_DISPLAY_CELLS` vertices, by keeping every k-th row and column (k the
smallest stride that fits), always including the last row and column so the mesh spans the
whole map.

Every position here is in the DEM frame, which is also the scene's (:mod:`roverpath_viewer.frames`
says the conventions and does the conversions).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverpath_viewer.frames import DemFrame, bilinear_height, dem_of_scene, scene_of_dem

FloatArray = NDArray[np.float64]

MAX_DISPLAY_CELLS = 250_000
MAX_FETCH_SIDE = 1024  # the analysis grid: at most this many cells a side (GET …?max_side=)
COLOUR_MODES = ("elevation", "slope", "roughness", "soil class", "orthoimage")

# Colour ramps as (position, r, g, b) control points, interpolated linearly. Earthy and
# desaturated, so that the saturated path colours stay distinguishable on top of them.
_ELEVATION_RAMP = np.array(
    [
        [0.00, 45, 38, 40],
        [0.30, 96, 74, 58],
        [0.60, 150, 118, 84],
        [0.85, 190, 165, 125],
        [1.00, 220, 205, 175],
    ]
)
_HAZARD_RAMP = np.array(  # grey-green (benign) → ochre → dark brown (steep or rough)
    [
        [0.00, 150, 170, 150],
        [0.45, 196, 182, 120],
        [0.75, 170, 110, 60],
        [1.00, 90, 50, 40],
    ]
)
NODATA_RGB = (40, 40, 40)
# soil classes: a colour per preset name (unknown names get grey)
SOIL_RGB = {  # mid-tones: the lit mesh washes light colours out
    "lunar-regolith-simulant": (125, 118, 110),
    "apollo-lunar-soil": (90, 92, 110),
    "dry-sand": (180, 140, 85),
    "lete-sand": (215, 165, 30),
}
UNKNOWN_SOIL_RGB = (150, 150, 150)


@dataclass(frozen=True)
class SoilLayer:
    """A soil map as the API gives it (``GET …/soil-maps/{id}?classes=true``): the class of
    every DEM cell (row 0 north) and the legend class → soil preset."""

    id: str
    classes: NDArray[np.int64]
    legend: dict[int, str]
    #: share of the DEM's cells under each preset, kept when ``classes`` are block modes
    cell_shares: dict[str, float] | None = None

    @classmethod
    def from_api(cls, record: dict[str, Any]) -> SoilLayer:
        classes = np.asarray(record["classes"], dtype=np.int64)
        legend = {int(k): str(v) for k, v in record["legend"].items()}
        return cls(str(record["id"]), classes, legend)

    def rgb(self) -> NDArray[np.uint8]:
        """(rows, cols, 3): each cell in the colour of its class's soil preset."""
        out = np.empty((*self.classes.shape, 3), dtype=np.uint8)
        out[:] = UNKNOWN_SOIL_RGB
        for cls_id, name in self.legend.items():
            out[self.classes == cls_id] = SOIL_RGB.get(name, UNKNOWN_SOIL_RGB)
        return out

    def on_blocks(self, step: int) -> SoilLayer:
        """The layer on the grid of ``step`` × ``step`` block means of the DEM (the viewer's
        grid of a terrain over 1024 cells a side): each block the class most of its cells
        have (ties: the lowest class id), blocks anchored at the south-west corner as the
        elevations' are (partial blocks along the north and east edges count the cells they
        have). Shares stay those of the DEM's cells."""
        if step == 1:
            return self
        rows, cols = self.classes.shape
        out_rows, out_cols = -(-rows // step), -(-cols // step)
        padded = np.full((out_rows * step, out_cols * step), -1, dtype=np.int64)
        padded[out_rows * step - rows :, :cols] = self.classes
        blocks = padded.reshape(out_rows, step, out_cols, step)
        ids = np.unique(self.classes)
        counts = np.stack([(blocks == k).sum(axis=(1, 3)) for k in ids])
        modes = ids[np.argmax(counts, axis=0)]  # argmax takes the first: the lowest id
        return SoilLayer(self.id, modes, self.legend, self.fractions())

    def fractions(self) -> dict[str, float]:
        """Share of the cells under each soil preset."""
        if self.cell_shares is not None:
            return dict(self.cell_shares)
        total = max(self.classes.size, 1)
        shares: dict[str, float] = {}
        for cls_id, name in self.legend.items():
            shares[name] = shares.get(name, 0.0) + float((self.classes == cls_id).sum()) / total
        return shares


@dataclass(frozen=True)
class TerrainGrid:
    """The viewer's grid: ``elevation_m`` (rows, cols), NaN for nodata, cells of
    ``resolution_m``; the DEM itself (``step`` 1) or the API's block means of ``step`` × ``step``
    DEM cells, its lower-left cell centred at ``offset_m`` in the DEM frame."""

    elevation_m: FloatArray
    resolution_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    offset_m: tuple[float, float] = (0.0, 0.0)
    step: int = 1

    @classmethod
    def from_api(cls, body: dict[str, Any]) -> TerrainGrid:
        """From the ``/elevation`` JSON (rows of numbers, null for nodata)."""
        z = np.array(
            [[np.nan if v is None else float(v) for v in row] for row in body["elevation_m"]],
            dtype=np.float64,
        )
        origin = body.get("origin_m") or (0.0, 0.0)
        offset = body.get("offset_m") or (0.0, 0.0)
        return cls(
            z,
            float(body["resolution_m"]),
            (float(origin[0]), float(origin[1])),
            (float(offset[0]), float(offset[1])),
            int(body.get("step", 1)),
        )

    @classmethod
    def from_npy(
        cls, content: bytes, headers: dict[str, str], record: dict[str, Any]
    ) -> TerrainGrid:
        """From ``GET …/elevation?format=npy`` (its bytes and headers, lower-case names) and
        the terrain's record (its ``origin_m``)."""
        z = np.load(io.BytesIO(content), allow_pickle=False)
        if z.ndim != 2:
            raise ValueError(f"the API sent an elevation array of shape {z.shape}, not 2-D")
        step = int(headers.get("x-elevation-step", "1"))
        resolution = float(headers.get("x-elevation-resolution-m", record["resolution_m"]))
        ox, oy = (float(v) for v in headers.get("x-elevation-offset-m", "0,0").split(","))
        origin = record.get("origin_m") or (0.0, 0.0)
        return cls(
            np.asarray(z, dtype=np.float64),
            resolution,
            (float(origin[0]), float(origin[1])),
            (ox, oy),
            step,
        )

    @classmethod
    def fetch(cls, api: Any, record: dict[str, Any]) -> TerrainGrid:
        """The viewer's grid of the terrain ``record`` through ``api`` (a RoverpathClient):
        binary, at most :data:`MAX_FETCH_SIDE` cells a side."""
        content, headers = api.elevation_npy(record["id"], max_side=MAX_FETCH_SIDE)
        return cls.from_npy(content, headers, record)

    @property
    def rows(self) -> int:
        return int(self.elevation_m.shape[0])

    @property
    def cols(self) -> int:
        return int(self.elevation_m.shape[1])

    @property
    def frame(self) -> DemFrame:
        return DemFrame(self.rows, self.cols, self.resolution_m, self.origin_m, self.offset_m)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the cell centres, DEM frame."""
        return self.frame.extent_m

    def xy_of(self, row: FloatArray, col: FloatArray) -> tuple[FloatArray, FloatArray]:
        """DEM-frame (x, y) of cell centres."""
        return self.frame.xy_of_cell(row, col)

    def height_at(self, x_m: FloatArray | float, y_m: FloatArray | float) -> FloatArray:
        """Bilinear elevation at DEM-frame (x, y); NaN off the map or next to nodata."""
        return bilinear_height(self.elevation_m, self.resolution_m, x_m, y_m, self.offset_m)

    def slope_deg(self) -> FloatArray:
        """Steepest slope of each cell (central differences), degrees."""
        gy, gx = np.gradient(self.elevation_m, self.resolution_m)
        return np.degrees(np.arctan(np.hypot(gx, gy)))

    def roughness_m(self, window: int = 3) -> FloatArray:
        """Standard deviation of elevation over a ``window``×``window`` neighbourhood, metres.

        A display layer in the spirit of the paper's Eq. (1) (the planner's own roughness uses
        the rover footprint along each heading).
        """
        z = self.elevation_m
        pad = window // 2
        padded = np.pad(z, pad, mode="edge")
        stack = np.stack(
            [
                padded[i : i + z.shape[0], j : j + z.shape[1]]
                for i in range(window)
                for j in range(window)
            ]
        )
        with np.errstate(invalid="ignore"):
            return np.asarray(np.nanstd(stack, axis=0), dtype=np.float64)

    def ray_hit(
        self, origin: tuple[float, float, float], direction: tuple[float, float, float]
    ) -> tuple[float, float, float] | None:
        """First point where a scene ray (a click's) meets the surface (march, then bisect), as
        DEM-frame (x, y, z), or None. The scene differs from the DEM frame by a shift at most,
        so the ray's direction carries over as it is."""
        o = dem_of_scene(np.asarray(origin, dtype=np.float64))
        v = np.asarray(direction, dtype=np.float64)
        norm = float(np.linalg.norm(v))
        if norm == 0:
            return None
        v = v / norm
        x_min, x_max, y_min, y_max = self.extent_m
        z_min = float(np.nanmin(self.elevation_m))
        z_max = float(np.nanmax(self.elevation_m))
        # the parameter range where the ray is inside the map's bounding box
        lo, hi = 0.0, np.inf
        for a, b, p, dv in ((x_min, x_max, o[0], v[0]), (y_min, y_max, o[1], v[1])):
            if abs(dv) < 1e-12:
                if not a <= p <= b:
                    return None
                continue
            t1, t2 = sorted(((a - p) / dv, (b - p) / dv))
            lo, hi = max(lo, t1), min(hi, t2)
        if abs(v[2]) > 1e-12:
            t1, t2 = sorted(((z_min - o[2]) / v[2], (z_max - o[2]) / v[2]))
            lo, hi = max(lo, t1), min(hi, t2)
        if not np.isfinite(hi) or hi < lo:
            return None
        step = 0.25 * self.resolution_m
        n = int(np.ceil((hi - lo) / step)) + 2
        t = np.linspace(lo, hi, max(n, 2))
        p = o[None, :] + t[:, None] * v[None, :]
        gap = p[:, 2] - self.height_at(p[:, 0], p[:, 1])
        below = np.nonzero(np.isfinite(gap) & (gap <= 0))[0]
        if below.size == 0:
            return None
        k = int(below[0])
        if k == 0:
            hit = p[0]
        else:
            a, b = t[k - 1], t[k]
            for _ in range(30):
                m = 0.5 * (a + b)
                q = o + m * v
                g = q[2] - float(self.height_at(q[0], q[1]))
                if np.isfinite(g) and g <= 0:
                    b = m
                else:
                    a = m
            hit = o + b * v
        return float(hit[0]), float(hit[1]), float(self.height_at(hit[0], hit[1]))


def display_stride(rows: int, cols: int, max_cells: int = MAX_DISPLAY_CELLS) -> int:
    """The smallest k such that every k-th row and column fits in ``max_cells``."""
    k = 1
    while ((rows - 1) // k + 1) * ((cols - 1) // k + 1) > max_cells:
        k += 1
    return k


def _kept(n: int, k: int) -> NDArray[np.int64]:
    idx = np.arange(0, n, k)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx.astype(np.int64)


def ramp_rgb(values: FloatArray, ramp: FloatArray, lo: float, hi: float) -> NDArray[np.uint8]:
    """Colours (…, 3) of ``values`` on a control-point ramp between ``lo`` and ``hi``."""
    span = hi - lo if hi > lo else 1.0
    u = np.clip((values - lo) / span, 0.0, 1.0)
    u = np.where(np.isfinite(u), u, 0.0)
    channels = [np.interp(u, ramp[:, 0], ramp[:, c]) for c in (1, 2, 3)]
    return np.round(np.stack(channels, axis=-1)).astype(np.uint8)


@dataclass(frozen=True)
class DisplayMesh:
    """A decimated mesh: ``vertices`` (V, 3) m, ``faces`` (F, 3), and the kept rows/cols."""

    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    stride: int

    @property
    def cells(self) -> int:
        return int(self.rows.size * self.cols.size)


def display_mesh(grid: TerrainGrid, max_cells: int = MAX_DISPLAY_CELLS) -> DisplayMesh:
    """Triangulate the kept rows and columns; triangles touching nodata are left out."""
    k = display_stride(grid.rows, grid.cols, max_cells)
    rows, cols = _kept(grid.rows, k), _kept(grid.cols, k)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    x, y = grid.xy_of(rr.astype(np.float64), cc.astype(np.float64))
    z = grid.elevation_m[rr, cc]
    valid = np.isfinite(z)
    vertices = scene_of_dem(np.stack([x, y, np.where(valid, z, 0.0)], axis=-1).reshape(-1, 3))
    nr, nc = rows.size, cols.size
    ids = np.arange(nr * nc).reshape(nr, nc)
    a, b = ids[:-1, :-1].ravel(), ids[:-1, 1:].ravel()
    c, d = ids[1:, :-1].ravel(), ids[1:, 1:].ravel()
    # counter-clockwise seen from +z: rows run south, so (a, c, b) turns left
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    ok = valid.ravel()
    faces = faces[ok[faces].all(axis=1)]
    return DisplayMesh(vertices.astype(np.float32), faces.astype(np.uint32), rows, cols, k)


def vertex_colours(
    grid: TerrainGrid,
    mesh: DisplayMesh,
    mode: str,
    soil: str | None = None,
    soil_layer: SoilLayer | None = None,
    ortho: NDArray[np.uint8] | None = None,
) -> NDArray[np.uint8]:
    """Colour of each mesh vertex (V, 3) in one of :data:`COLOUR_MODES`; "soil class" uses
    ``soil_layer`` when given (it must have the grid's shape), else the uniform ``soil``;
    "orthoimage" the image's colour at each vertex (``ortho``: RGBA on the grid's cells, as
    ``GET …/images/{id}/pixels`` gives it), the elevation colours where it covers nothing."""
    rr, cc = np.meshgrid(mesh.rows, mesh.cols, indexing="ij")
    if mode == "orthoimage":
        rgb = vertex_colours(grid, mesh, "elevation").reshape(*rr.shape, 3)
        if ortho is not None:
            if ortho.shape[:2] != grid.elevation_m.shape:
                raise ValueError(
                    f"the image is {ortho.shape[:2]}, the grid {grid.elevation_m.shape}"
                )
            pixels = ortho[rr, cc]
            covered = pixels[..., 3] > 0
            rgb[covered] = pixels[covered][:, :3]
        return rgb.reshape(-1, 3)
    if mode == "elevation":
        layer = grid.elevation_m
        rgb = ramp_rgb(layer[rr, cc], _ELEVATION_RAMP, *_finite_range(layer))
    elif mode == "slope":
        rgb = ramp_rgb(grid.slope_deg()[rr, cc], _HAZARD_RAMP, 0.0, 30.0)
    elif mode == "roughness":
        layer = grid.roughness_m()
        rgb = ramp_rgb(layer[rr, cc], _HAZARD_RAMP, 0.0, max(_finite_range(layer)[1], 1e-6))
    elif mode == "soil class" and soil_layer is not None:
        if soil_layer.classes.shape != grid.elevation_m.shape:
            raise ValueError(
                f"the soil map is {soil_layer.classes.shape}, the terrain {grid.elevation_m.shape}"
            )
        rgb = soil_layer.rgb()[rr, cc]
    elif mode == "soil class":
        colour = SOIL_RGB.get(soil or "", UNKNOWN_SOIL_RGB)
        rgb = np.broadcast_to(np.array(colour, dtype=np.uint8), (*rr.shape, 3)).copy()
    else:
        raise ValueError(f"unknown colour mode {mode!r}; choose one of {COLOUR_MODES}")
    nodata = ~np.isfinite(grid.elevation_m[rr, cc])
    rgb[nodata] = NODATA_RGB
    return rgb.reshape(-1, 3)


def soil_legend_html(layer: SoilLayer | None, soil: str | None) -> str:
    """A swatch per soil preset of the map (with its share of the cells), or the one uniform
    soil when there is no map."""

    def swatch(name: str) -> str:
        r, g, b = SOIL_RGB.get(name, UNKNOWN_SOIL_RGB)
        return (
            f'<span style="display:inline-block;width:12px;height:12px;'
            f'background:rgb({r},{g},{b});border:1px solid #555"></span> {name}'
        )

    if layer is None:
        name = soil or "the default soil"
        return f"{swatch(name)} everywhere (no soil map: the plan's uniform soil preset)"
    parts = [
        f"{swatch(name)} {100 * share:.0f} %" for name, share in sorted(layer.fractions().items())
    ]
    return f"soil map <code>{layer.id[:8]}</code>: " + " · ".join(parts)


def legend_range(grid: TerrainGrid, mode: str) -> str:
    """One line saying what the colours of ``mode`` span."""
    if mode == "elevation":
        lo, hi = _finite_range(grid.elevation_m)
        return f"elevation {lo:.2f} m (dark) to {hi:.2f} m (light)"
    if mode == "slope":
        return "slope 0° (grey-green) to 30° and more (dark brown)"
    if mode == "roughness":
        hi = _finite_range(grid.roughness_m())[1]
        return f"roughness (3×3 std. dev.) 0 to {hi * 100:.1f} cm"
    if mode == "orthoimage":
        return (
            "orthoimage: the uploaded image draped on the terrain (elevation colours where it "
            "has no pixels)"
        )
    return "soil class: the colour of each cell's soil preset (legend below)"


def _finite_range(layer: FloatArray) -> tuple[float, float]:
    finite = layer[np.isfinite(layer)]
    if finite.size == 0:
        return 0.0, 1.0
    return float(finite.min()), float(finite.max())


def drape(
    grid: TerrainGrid, xy: FloatArray, lift_m: float, spacing_m: float | None = None
) -> FloatArray:
    """Scene points (N, 3) along the DEM-frame polyline ``xy`` (M, 2), resampled every
    ``spacing_m`` (half a cell by default), at the surface height plus ``lift_m``."""
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    if len(xy) < 2:
        z = grid.height_at(xy[:, 0], xy[:, 1]) + lift_m
        return scene_of_dem(np.column_stack([xy, z]))
    spacing = spacing_m or 0.5 * grid.resolution_m
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / spacing)) + 1, 2)
    si = np.linspace(0.0, s[-1], n)
    x = np.interp(si, s, xy[:, 0])
    y = np.interp(si, s, xy[:, 1])
    z = grid.height_at(x, y)
    z = np.where(np.isfinite(z), z, np.nanmean(z) if np.isfinite(z).any() else 0.0)
    return scene_of_dem(np.column_stack([x, y, z + lift_m]))


def nice_scale_m(span_m: float) -> float:
    """A round scale-bar length of about a fifth of ``span_m`` (1, 2 or 5 × 10^k)."""
    target = max(span_m / 5.0, 1e-9)
    power = 10.0 ** np.floor(np.log10(target))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * power >= target:
            return float(m * power)
    return float(10 * power)
