"""The results file: written whole or not at all."""

import json

import pytest

from mjx_strike import evaluation


def test_results_are_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "results.json"
    with pytest.raises(TypeError, match="not JSON serializable"):
        evaluation.write_json(path, {"frameworks": {"bad": object()}})
    assert list(tmp_path.iterdir()) == []
    evaluation.write_json(path, {"frameworks": {}})
    assert json.loads(path.read_text()) == {"frameworks": {}} and list(tmp_path.iterdir()) == [path]
