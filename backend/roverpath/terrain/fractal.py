"""Fractal terrain by spectral synthesis of fractional Brownian motion (fBm).

A 2-D fBm surface with Hurst exponent H has a power spectral density S(k) ∝ |k|^−(2H+2), so
its Fourier amplitudes fall as |k|^−(H+1) (Voss, "Fractal forgeries", in *The Science of Fractal
Images*, 1988). We colour the spectrum of seeded white noise with that law and transform back.
The inverse FFT is periodic, so the surface is synthesised on a grid at least twice the requested
size and the requested window is cropped from it: opposite edges of the result are not forced to
match. The crop has its mean removed and is scaled to the requested RMS height.

The paper's demonstration terrain (§5.2, Fig. 5) is an 8 m × 8 m fractal map of 50×50 nodes
(reference 19 of the paper) with a small hill that the shortest path climbs. Our default demo is
:func:`default_demo_terrain`: fBm plus a Gaussian hill; docs/planning.md shows it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from roverpath.errors import InputError
from roverpath.terrain.model import DEFAULT_MAX_CELLS, Terrain, make_terrain


@dataclass(frozen=True)
class Hill:
    """A Gaussian hill z = height·exp(−r²/(2σ²)) added to the fractal; centre in the DEM frame."""

    x_m: float
    y_m: float
    height_m: float
    sigma_m: float


@dataclass(frozen=True)
class FractalSpec:
    """Parameters of :func:`fractal_terrain`.

    ``nodes`` cells per side of size ``size_m / nodes`` (so 8 m and 50 nodes give 0.16 m cells);
    ``sigma_m`` is the RMS height of the fractal part (before any hill is added).
    """

    size_m: float = 8.0
    nodes: int = 50
    hurst: float = 0.8
    sigma_m: float = 0.17
    seed: int = 0
    hill: Hill | None = None

    def __post_init__(self) -> None:
        for name in ("size_m", "hurst", "sigma_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"{name} must be a number, got {value!r}.")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise InputError(f"seed must be a non-negative integer, got {self.seed!r}.")
        if not (math.isfinite(self.size_m) and self.size_m > 0):
            raise InputError(f"size_m must be a positive number of metres, got {self.size_m!r}.")
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 3:
            raise InputError(f"nodes must be an integer of at least 3, got {self.nodes!r}.")
        if not 0.0 < self.hurst < 1.0:
            raise InputError(f"hurst must lie strictly between 0 and 1, got {self.hurst!r}.")
        if not (math.isfinite(self.sigma_m) and self.sigma_m >= 0):
            raise InputError(f"sigma_m must be a non-negative RMS height, got {self.sigma_m!r}.")
        if self.seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {self.seed!r}.")

    @property
    def resolution_m(self) -> float:
        return self.size_m / self.nodes


def fbm_surface(nodes: int, hurst: float, seed: int, *, oversample: int = 2) -> NDArray[np.float64]:
    """A ``(nodes, nodes)`` fBm surface with zero mean and unit RMS height.

    Synthesised on an ``m × m`` periodic grid, ``m`` the next power of two ≥ ``oversample·nodes``,
    and cropped from its corner.
    """
    m = 1 << max(3, math.ceil(math.log2(oversample * nodes)))
    rng = np.random.default_rng(seed)
    noise_spectrum = np.fft.rfft2(rng.standard_normal((m, m)))
    ky = np.fft.fftfreq(m)[:, None]
    kx = np.fft.rfftfreq(m)[None, :]
    k = np.hypot(kx, ky)
    k[0, 0] = 1.0  # the DC term is removed below; avoid dividing by zero
    amplitude = k ** -(hurst + 1.0)
    amplitude[0, 0] = 0.0
    surface = np.fft.irfft2(noise_spectrum * amplitude, s=(m, m))[:nodes, :nodes]
    surface = surface - surface.mean()
    rms = float(np.sqrt(np.mean(surface**2)))
    return surface / rms if rms > 0 else surface


def fractal_terrain(spec: FractalSpec, *, max_cells: int = DEFAULT_MAX_CELLS) -> Terrain:
    """The DEM of ``spec``: fBm scaled to ``sigma_m`` plus the optional hill."""
    from roverpath.terrain.model import check_grid_size

    check_grid_size(spec.nodes, spec.nodes, max_cells=max_cells)
    z = spec.sigma_m * fbm_surface(spec.nodes, spec.hurst, spec.seed)
    d = spec.resolution_m
    if spec.hill is not None:
        index = np.arange(spec.nodes)
        y = (spec.nodes - 1 - index)[:, None] * d  # row 0 is the northern edge
        x = index[None, :] * d
        r2 = (x - spec.hill.x_m) ** 2 + (y - spec.hill.y_m) ** 2
        z = z + spec.hill.height_m * np.exp(-r2 / (2.0 * spec.hill.sigma_m**2))
    metadata: dict[str, object] = {"generator": "fbm-spectral", **asdict(spec)}
    return make_terrain(z, d, "fractal", metadata=metadata, max_cells=max_cells)


# The default paper-like demo (paper Fig. 5; docs/planning.md). Chosen by a scan (seeds 0–39, RMS
# 0.12/0.14 m, hills 0.3–0.5 m high and 1.0/1.3 m wide) for a map on which the default sweep from
# (1, 1) to (7, 7) gives 3–6 candidates, the shortest passing over the hill and the most cautious
# staying more than 1.5 hill widths away and being the longest, and on which the default rover
# reaches the goal on every candidate with the most cautious rolling least and the shortest not
# the least energy — the paper's Table 2 in kind. docs/planning.md and docs/paper-reproduction.md
# show the result.
DEFAULT_DEMO_SPEC = FractalSpec(
    size_m=8.0,
    nodes=50,
    hurst=0.8,
    sigma_m=0.12,
    seed=30,
    hill=Hill(x_m=4.0, y_m=4.0, height_m=0.4, sigma_m=1.0),
)
DEFAULT_DEMO_START_M = (1.0, 1.0)
DEFAULT_DEMO_GOAL_M = (7.0, 7.0)


def default_demo_terrain() -> Terrain:
    """The default 8 m × 8 m, 50×50 demo terrain (see :data:`DEFAULT_DEMO_SPEC`)."""
    return fractal_terrain(DEFAULT_DEMO_SPEC)


# A second, gentler scene whose candidates' dynamic mobility indices fall inside the ranges of
# the paper's Table 2 rounded outwards (max pitch 4–10°, max roll 4–13°, 180–220 s), which the
# default demo's steeper climbs do not (docs/paper-reproduction.md, "A second scene"). Chosen by a
# planning-only scan (RMS 0.05–0.08 m, seeds 0–119, no hill, 10 m map, start (1, 1) m, goal
# (9, 9) m) for ≥ 3 candidates of 11.2–13.9 m whose static max pitch stays ≤ 10° and static
# max roll spans 5.5° to ≥ 9°, then simulated; docs/paper_ranges_scene.py reruns it.
# The CLI: roverpath terrain fractal --size-m 10 --nodes 62 --sigma-m 0.07 --seed 31 ...
PAPER_RANGES_SPEC = FractalSpec(size_m=10.0, nodes=62, hurst=0.8, sigma_m=0.07, seed=31)
PAPER_RANGES_START_M = (1.0, 1.0)
PAPER_RANGES_GOAL_M = (9.0, 9.0)


def paper_ranges_terrain() -> Terrain:
    """The 10 m × 10 m, 62×62 scene of :data:`PAPER_RANGES_SPEC` (0.16 m cells, as the demo)."""
    return fractal_terrain(PAPER_RANGES_SPEC)
