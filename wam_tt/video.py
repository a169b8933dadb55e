"""Episodes as MP4 videos (and single PNG frames), rendered offscreen by MuJoCo from a camera of the scene.

A video is a replay, not a second simulation: each frame copies the episode's measured joint positions and true
ball centre into a fresh `MjData` of the trial's compiled scene and runs `mj_forward`, so what is drawn is what
the recording and the judge saw. Frame k shows sim time `k / (fps * slowdown)` (the last control tick at or
before it), so `slowdown=4` plays the strike four times slower than real time, in four times as many frames.

Encoding: raw RGB frames are piped to the system `ffmpeg` (H.264 in MP4). None of the project's dependencies
writes MP4 (Pillow and matplotlib do not encode H.264 themselves; matplotlib's animation writer calls the same
`ffmpeg`), and no encoder package may be added, so a machine without `ffmpeg` gets one clear line saying so.

OpenGL: MuJoCo binds its context backend once, when `mujoco` is first imported (`MUJOCO_GL`; unset means GLFW,
which needs a display). This module sets `MUJOCO_GL=egl` if nothing has imported mujoco yet; if the process
already bound GLFW (the `wam-tt` command imports mujoco on start-up), or the bound backend cannot make a
context, the frames are rendered in a fresh interpreter with `MUJOCO_GL=egl`, then `osmesa`.
"""

from __future__ import annotations

import contextlib
import functools
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wam_tt.fileio import atomic_path

if TYPE_CHECKING:
    from collections.abc import Iterator

    from wam_tt.config import Config
    from wam_tt.episode import Episode, TrialResult

# before mujoco's first import only: afterwards it would change nothing here and only mislead child processes
if "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")

HEADLESS_BACKENDS = ("egl", "osmesa")
#: H.264 encoders in order of preference; mpeg4 (MPEG-4 part 2) is built into every ffmpeg
_ENCODERS = ("libx264", "libopenh264", "mpeg4")
_NO_CONTEXT_STATUS = 3  # a child's exit status when its backend made no OpenGL context
_CHILD_TIMEOUT_S = 600.0
_CHILD_CODE = "import sys; from wam_tt.video import _child_main; sys.exit(_child_main(sys.argv[1]))"


class VideoError(Exception):
    """A video cannot be made (bad camera or size, no ffmpeg, no OpenGL context), in one line."""


class _NoContextError(VideoError):
    """This OpenGL backend could not make a context; another backend may."""


@dataclass
class _Job:
    """Everything needed to render, picklable so that a fresh interpreter can do it."""

    cfg: Config              # the scenario's configuration (the hanging scenario's scene has the string)
    scenario: str
    seed: int
    q: np.ndarray            # (F, n) joint positions, one row per output frame
    ball: np.ndarray         # (F, 3) true ball centre per frame
    camera: str
    width: int
    height: int
    path: Path
    fps: float | None        # None: write the single frame as PNG


def render_episode(cfg: Config, result: TrialResult, episode: Episode, path: str | Path, camera: str = "overview",
                   slowdown: float = 1.0, fps: float = 30, width: int = 640, height: int = 360) -> Path:
    """Write `episode` (a trial of `cfg` that gave `result`) as an MP4 seen from `camera`; returns the path.

    `slowdown` > 1 plays slower than real time (the video lasts `slowdown` times the episode). Width and height
    must be even (H.264's 4:2:0 colour) and within the scene's offscreen buffer (1280 x 720). Raises
    `VideoError` (one line) for bad arguments, a missing `ffmpeg` or no OpenGL context.
    """
    if not slowdown > 0 or not fps > 0:
        raise VideoError(f"slowdown and fps must be positive (got slowdown {slowdown}, fps {fps})")
    if width % 2 or height % 2:
        raise VideoError(f"video width and height must be even (got {width} x {height})")
    times = frame_times(episode.time, slowdown, fps)
    job = _job(cfg, result, episode, times, camera, width, height, path, fps)
    # after the request's own checks (a bad request is named first on any machine), before rendering anything
    ffmpeg_path()
    _run(job)
    return job.path


def render_still(cfg: Config, result: TrialResult, episode: Episode, path: str | Path, t: float,
                 camera: str = "overview", width: int = 1280, height: int = 720) -> Path:
    """Write the episode at sim time `t` (the last control tick at or before it) as a PNG; returns the path."""
    job = _job(cfg, result, episode, np.array([t]), camera, width, height, path, None)
    _run(job)
    return job.path


def frame_times(time: np.ndarray, slowdown: float, fps: float) -> np.ndarray:
    """The sim times shown by the frames of a video of an episode logged at `time`: one per 1/fps of video."""
    if len(time) == 0:
        raise VideoError("the episode is empty: nothing to render")
    step = 1.0 / (fps * slowdown)  # of sim time per frame
    n = int(np.floor((time[-1] - time[0]) / step + 1e-9)) + 1
    return time[0] + step * np.arange(n)


def _job(cfg: Config, result: TrialResult, episode: Episode, times: np.ndarray, camera: str, width: int,
         height: int, path: str | Path, fps: float | None) -> _Job:
    from wam_tt import episode as episode_mod

    cfg = episode_mod.scenario_config(cfg, result.scenario)
    model = episode_mod.scenario_scene(cfg, result.scenario).model
    cameras = [model.camera(i).name for i in range(model.ncam)]
    if camera not in cameras:
        raise VideoError(f"no camera '{camera}' in the scene (cameras: {', '.join(cameras)})")
    buf_w, buf_h = model.vis.global_.offwidth, model.vis.global_.offheight
    if not (0 < width <= buf_w and 0 < height <= buf_h):
        raise VideoError(f"image size {width} x {height} is outside the offscreen buffer's {buf_w} x {buf_h}")
    # the tick each frame shows: the last one at or before its time (a tick is 2 ms, a frame 33 ms)
    ticks = np.clip(np.searchsorted(episode.time, times + 1e-9, side="right") - 1, 0, len(episode.time) - 1)
    return _Job(cfg, result.scenario, result.seed, episode.q[ticks], episode.ball_pos[ticks], camera, width,
                height, Path(path), fps)


# --------------------------------------------------------------------------------------------- running

def _bound_backend() -> str:
    """The OpenGL backend this process's mujoco was imported with: 'egl', 'osmesa', 'glfw', ..."""
    from mujoco import gl_context

    cls = getattr(gl_context, "GLContext", None)
    return getattr(cls, "__module__", "").rpartition(".")[2]


def _run(job: _Job) -> None:
    """Render here if this process's backend can, else (or if it fails to make a context) in a child."""
    job.path.parent.mkdir(parents=True, exist_ok=True)
    bound = _bound_backend()
    failures = []
    # a backend chosen explicitly (MUJOCO_GL=glfw with a display, say) is worth a try in this process
    if bound in HEADLESS_BACKENDS or os.environ.get("MUJOCO_GL", "").lower() == bound:
        try:
            _execute(job)
        except _NoContextError as exc:
            failures.append(f"{bound}: {exc}")
        else:
            return
    for backend in HEADLESS_BACKENDS:
        if backend == bound and failures:
            continue  # already failed here
        try:
            _execute_in_child(job, backend)
        except _NoContextError as exc:
            failures.append(f"{backend}: {exc}")
        else:
            return
    raise VideoError("no offscreen OpenGL context (" + "; ".join(failures) + "): install EGL or OSMesa "
                     "(Debian: libegl1 or libosmesa6)")


def _execute_in_child(job: _Job, backend: str) -> None:
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    with tempfile.NamedTemporaryFile(suffix=".pkl", delete=False) as f:
        pickle.dump(job, f)
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD_CODE, f.name], env=env, capture_output=True, text=True, timeout=_CHILD_TIMEOUT_S, check=False)
    finally:
        Path(f.name).unlink(missing_ok=True)
    last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    if proc.returncode == _NO_CONTEXT_STATUS:
        raise _NoContextError(last)
    if proc.returncode != 0:
        raise VideoError(last.removeprefix("VideoError: "))


def _child_main(job_file: str) -> int:
    """Entry point of the rendering child: status 0, 3 when no context could be made, 1 on another error."""
    with Path(job_file).open("rb") as f:
        job = pickle.load(f)  # our own file, written by the parent a moment ago
    try:
        _execute(job)
    except _NoContextError as exc:
        print(exc, file=sys.stderr)
        return _NO_CONTEXT_STATUS
    except VideoError as exc:
        print(f"VideoError: {exc}", file=sys.stderr)
        return 1
    return 0


def _execute(job: _Job) -> None:
    """Render the job's frames in this process and write them to a temporary name, renamed when complete."""
    try:
        with atomic_path(job.path) as tmp:
            frames = _frames(job)
            if job.fps is None:
                # Pillow: matplotlib's own dependency; RGB, where matplotlib writes RGBA
                from PIL import Image

                Image.fromarray(next(frames)).save(tmp, format="PNG")
            else:
                _encode(frames, tmp, job.width, job.height, job.fps)
    except OSError as exc:
        raise VideoError(f"cannot write '{job.path}': {exc}") from None


def _frames(job: _Job) -> Iterator[np.ndarray]:
    """The job's frames as (height, width, 3) uint8 RGB, one at a time (a whole video would not fit memory)."""
    try:
        # in a child, importing mujoco is where a backend without its library fails (PyOpenGL finds no GL)
        import mujoco

        from wam_tt import episode as episode_mod
        from wam_tt.world import scene as scene_mod
    except (ImportError, AttributeError) as exc:
        raise _NoContextError(f"cannot import mujoco ({exc})") from None
    scene = episode_mod.scenario_scene(job.cfg, job.scenario)
    model = scene.model
    if job.scenario == "hanging":
        # the string is placed per seed; the cached scene is shared, so place it on a private copy
        model = model.__copy__()
        scene_mod.place_string(model, *episode_mod.hanging_ball(job.cfg, job.seed))
    try:
        renderer = mujoco.Renderer(model, job.height, job.width)
    except Exception as exc:  # noqa: BLE001 - each backend fails its own way (ImportError, RuntimeError, GLError)
        text = str(exc).strip().splitlines()
        raise _NoContextError(text[0] if text else type(exc).__name__) from None
    return _replay(renderer, model, scene.arm_qpos, scene.ball_qpos, job)


def _replay(renderer, model, arm_qpos: np.ndarray, ball_qpos: int, job: _Job) -> Iterator[np.ndarray]:
    import mujoco

    data = mujoco.MjData(model)
    # the episode keeps no ball orientation: the ball is a uniform sphere, so identity looks the same
    data.qpos[ball_qpos + 3:ball_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
    camera = model.camera(job.camera).id
    try:
        for q, ball in zip(job.q, job.ball, strict=True):
            data.qpos[arm_qpos] = q
            data.qpos[ball_qpos:ball_qpos + 3] = ball
            # mj_forward, not only kinematics: the hanging ball's string (a tendon) needs its path computed
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            yield renderer.render()
    finally:
        renderer.close()


# -------------------------------------------------------------------------------------------- encoding

def ffmpeg_path() -> str:
    """The `ffmpeg` executable on PATH, or a `VideoError` saying it is missing."""
    path = shutil.which("ffmpeg")
    if path is None:
        raise VideoError("writing MP4 needs the ffmpeg program, which is not on PATH "
                         "(install it: apt-get install ffmpeg, brew install ffmpeg or conda install ffmpeg)")
    return path


@functools.cache
def _encoder(ffmpeg: str) -> str:
    """The best video encoder this ffmpeg was built with (builds differ: conda's may lack libx264)."""
    out = subprocess.run([ffmpeg, "-hide_banner", "-encoders"], capture_output=True, text=True, check=False).stdout
    names = {line.split()[1] for line in out.splitlines() if len(line.split()) > 1}
    return next((e for e in _ENCODERS if e in names), "mpeg4")


def _encode(frames: Iterator[np.ndarray], path: Path, width: int, height: int, fps: float) -> None:
    ffmpeg = ffmpeg_path()
    encoder = _encoder(ffmpeg)
    quality = ["-crf", "20", "-preset", "medium"] if encoder == "libx264" else ["-q:v", "3"]
    command = [ffmpeg, "-hide_banner", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-framerate", str(fps),
               "-i", "pipe:0", "-an", "-c:v", encoder, *quality,
               # yuv420p: what browsers and players decode; faststart: playable while downloading
               "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", str(path)]
    # ffmpeg's messages go to a file, not a pipe nobody reads while frames are written (it could fill and block)
    with tempfile.TemporaryFile(mode="w+") as log:
        proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log)
        try:
            with contextlib.suppress(BrokenPipeError):  # ffmpeg died: its status and log say why
                for frame in frames:
                    proc.stdin.write(frame.tobytes())
            with contextlib.suppress(BrokenPipeError):
                proc.stdin.close()
            status = proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if status != 0:
            log.seek(0)
            lines = [s.strip() for s in log.read().splitlines() if s.strip()]
            raise VideoError(f"ffmpeg failed ({lines[-1] if lines else f'exit status {status}'})")
