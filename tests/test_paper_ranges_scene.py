"""The second demonstration scene (terrain.fractal.PAPER_RANGES_SPEC): every candidate reaches
the goal with indices inside the ranges of the paper's Table 2 (docs/paper-reproduction.md).

One pipeline run, about 25 s of CPU. The bounds are the table's ranges widened to whole
degrees and 10 s (max pitch 4–10°, max roll 4–13°, 180–220 s), as the scene was chosen for.
"""

from __future__ import annotations

import pytest

from roverpath.pipeline import run_pipeline
from roverpath.terrain.fractal import (
    PAPER_RANGES_GOAL_M,
    PAPER_RANGES_START_M,
    paper_ranges_terrain,
)


@pytest.mark.slow
def test_the_second_scenes_candidates_fall_in_table_2s_ranges() -> None:
    result = run_pipeline(paper_ranges_terrain(), PAPER_RANGES_START_M, PAPER_RANGES_GOAL_M)
    assert len(result.indices) >= 3
    for label, idx in result.indices.items():
        assert idx.status == "reached", label
        assert 4.0 <= idx.max_pitch_deg <= 10.0, label
        assert 4.0 <= idx.max_roll_deg <= 13.0, label
        assert 180.0 <= idx.elapsed_s <= 220.0, label
    assert result.recommendation.label is not None
