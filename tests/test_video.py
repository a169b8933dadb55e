"""`video.render_episode`: a short real trial rendered offscreen and encoded, then decoded by ffprobe.

The frames come from MuJoCo's offscreen renderer (EGL, else OSMesa, in a child interpreter when this process's
mujoco was imported for GLFW); the MP4 from the system ffmpeg. Skipped only when ffmpeg or ffprobe is missing.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from wam_tt import video
from wam_tt.config import from_dict
from wam_tt.episode import run_trial

DURATION = 0.3  # [s] of simulated trial
FPS = 30


@pytest.fixture(scope="module")
def short_trial():
    cfg = from_dict({"trial": {"duration": DURATION}})
    result, episode = run_trial(cfg, "launcher", 0, keep_episode=True)
    return cfg, result, episode


def _probe(path) -> dict:
    out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                          "stream=codec_name,width,height,nb_read_frames", "-of", "json", str(path)],
                         capture_output=True, text=True, check=True, timeout=60)
    return json.loads(out.stdout)["streams"][0]


# in_child: as under `wam-tt`, whose mujoco was imported for GLFW: the frames are rendered in a fresh interpreter
@pytest.mark.parametrize(("slowdown", "in_child"), [(1.0, False), (2.0, True)])
def test_rendered_video_decodes_with_one_frame_per_step(short_trial, tmp_path, monkeypatch, slowdown, in_child):
    if shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None:
        pytest.skip("no video encoder: the ffmpeg and ffprobe programs are not on PATH")
    if in_child:
        monkeypatch.setattr(video, "_bound_backend", lambda: "glfw")
        monkeypatch.delenv("MUJOCO_GL", raising=False)
    cfg, result, episode = short_trial
    path = video.render_episode(cfg, result, episode, tmp_path / "trial.mp4", slowdown=slowdown, fps=FPS,
                                width=160, height=90)
    assert path == tmp_path / "trial.mp4"
    assert path.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["trial.mp4"]  # no temporary file left behind
    stream = _probe(path)
    assert (stream["width"], stream["height"]) == (160, 90)
    # slowed down n times, the video lasts n times the episode: n times as many frames at the same rate
    assert abs(int(stream["nb_read_frames"]) - DURATION * FPS * slowdown) <= 1


def test_bad_requests_fail_in_one_line_before_rendering(short_trial, tmp_path, monkeypatch):
    cfg, result, episode = short_trial
    with pytest.raises(video.VideoError, match="no camera 'ceiling'.*overview"):
        video.render_episode(cfg, result, episode, tmp_path / "a.mp4", camera="ceiling")
    with pytest.raises(video.VideoError, match="even"):
        video.render_episode(cfg, result, episode, tmp_path / "a.mp4", width=161)
    with pytest.raises(video.VideoError, match="slowdown"):
        video.render_episode(cfg, result, episode, tmp_path / "a.mp4", slowdown=0)
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg there
    with pytest.raises(video.VideoError, match="needs the ffmpeg program") as info:
        video.render_episode(cfg, result, episode, tmp_path / "a.mp4")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "a.mp4").exists()
