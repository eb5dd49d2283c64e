"""Videos of episodes: frames to MP4, or to a GIF where ffmpeg is missing."""


import numpy as np
from PIL import Image

from mjx_strike import evaluation
from mjx_strike.evaluation import video


def test_video_recorder_writes_a_gif_without_ffmpeg(tmp_path, monkeypatch):
    monkeypatch.setattr(video.shutil, "which", lambda name: None)
    recorder = evaluation.VideoRecorder(width=32, height=24)
    recorder.frames = [np.full((24, 32, 3), value, np.uint8) for value in (0, 120, 250)]
    written = recorder.save(tmp_path / "clip.mp4")
    assert written == tmp_path / "clip.gif"
    with Image.open(written) as image:
        assert image.n_frames == 3
