"""Kill trials at a small size (benchmarks/kill_trials.py runs them at full size): a stage killed
with SIGKILL at random moments and rerun ends exactly as an uninterrupted run, leaving no
temporary files (photo scenes of ``reconstruct-dataset`` too); training killed and resumed from
its last checkpoint finishes."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from kill_trials import trials  # noqa: E402


@pytest.mark.slow
def test_killed_stages_resume_to_the_uninterrupted_result(tmp_path):
    results = trials(tmp_path / "kill", count=1, seed=3)
    assert set(results) == {"generate", "render", "extract", "reconstruct", "train"}
    for stage, result in results.items():
        assert result["kills"] >= 1, stage
        assert result["mismatches"] == 0 and result["temporary files left"] == 0, (stage, result)
