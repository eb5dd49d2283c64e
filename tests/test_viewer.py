"""``evaluate.py --viewer``: without a screen it stops at once with one line and exit 2; the
frames it would replay are recorded from a real episode."""

import numpy as np
import pytest

from mjx_strike import evaluate as evaluate_cli
from mjx_strike.decision.policies import scripted_lowlevel_policy
from mjx_strike.evaluation import frameworks
from mjx_strike.evaluation.config import EvaluationConfig
from mjx_strike.pictures.viewer import ReplayRecorder, display_problem
from mjx_strike.scene.io import load_scenes

SCENE = next(scene for scene in load_scenes("scenes/paper12.json") if scene.name == "s02")


@pytest.mark.parametrize("display", [None, ":97"], ids=["no DISPLAY", "a DISPLAY nobody serves"])
def test_viewer_without_a_screen_exits_2_before_any_episode(display, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        monkeypatch.setenv("DISPLAY", display)
    out = tmp_path / "results.json"
    assert evaluate_cli.main(["--scenes", "2", "--viewer", "s02", "--json", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("evaluate.py: error: --viewer: no display") and "\n" not in message
    assert display_problem() is not None
    assert not out.exists() and not any(tmp_path.iterdir())


def test_the_replay_recorder_keeps_every_frame_of_an_episode():
    recorder = ReplayRecorder()
    record = frameworks.get("astar_lowlevel").run_episode(SCENE, scripted_lowlevel_policy, EvaluationConfig(), 0,
                                                          frame_hook=recorder)
    assert recorder.model is not None and len(recorder.frames) > 10
    assert recorder.frames[0].shape == (recorder.model.nq,)
    # The target moved between the first frame and the last.
    assert abs(recorder.frames[-1] - recorder.frames[0]).max() > 0.01
    assert record.strikes >= 1
    # The replay waits what the simulation took between frames: the hook's every 4 substeps.
    intervals = recorder.intervals()
    assert len(intervals) == len(recorder.frames)
    np.testing.assert_allclose(intervals, 4 * recorder.model.opt.timestep, rtol=1e-6)
