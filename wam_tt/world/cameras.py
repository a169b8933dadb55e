"""The world's cameras: the true ball in, noisy pixel frames out, delivered late.

`CameraRig.capture(true_ball_pos, time, occluders)` is where ground truth becomes camera data. It projects the
true ball centre through each camera (`camera_model.Camera`, with its lens), adds pixel noise, drops frames,
invents false blobs, checks occlusion by ray casting in the world's MuJoCo model (`world.occlusion.Occluders`),
and stamps the frame with its capture and delivery times. In the realistic world (a `world.camera_truth.RigTruth`)
the cameras are the true ones, off the calibration, and `Faults` adds the trial's timing and detection faults:
stamp jitter and clock offset, unsynchronised exposures, bursty misses (`BurstyMisses`), a persistent false blob,
motion blur. `DelayLine` holds frames until their delivery time, so the brain sees
them late, as RTblob did. `make_rig` picks this projected rig or the rendered one (`world.rendered_cameras`).
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Protocol

import numpy as np

from wam_tt.camera_model import Frame, Measurement, cameras_from_config

if TYPE_CHECKING:
    from wam_tt.config import Config, PerceptionConfig
    from wam_tt.world.camera_truth import FalseBlob, RigTruth


class LineOfSight(Protocol):
    """What the rig needs to know of the world to model occlusion (world.occlusion.Occluders provides it)."""

    def blocked(self, origin: np.ndarray, target: np.ndarray) -> bool: ...


class BurstyMisses:
    """Each camera's misses as a Gilbert-Elliott chain: a good state that sees and a bad one that misses.

    A camera leaves the bad state with probability 1/burst per frame, so its bursts last `burst` frames on
    average (geometric); it enters it with probability rate / (burst (1 - rate)), so that the chain spends the
    fraction `rate` of the frames in it (possible while rate <= burst / (burst + 1); above, the chain enters the
    bad state every good frame and misses less than `rate`). It starts in its stationary distribution."""

    def __init__(self, rates, bursts, rng: np.random.Generator):
        rates, bursts = np.asarray(rates, dtype=float), np.asarray(bursts, dtype=float)
        self.leave = (1.0 / bursts).tolist()
        self.enter = np.minimum(rates / (bursts * (1.0 - rates)), 1.0).tolist()
        self.rng = rng
        self.missing = (rng.random(len(rates)) < rates).tolist()

    def step(self) -> list[bool]:
        """Advance one frame; whether each camera misses it."""
        draws = self.rng.random(len(self.missing)).tolist()
        self.missing = [(d >= leave) if miss else (d < enter)
                        for d, miss, leave, enter in zip(draws, self.missing, self.leave, self.enter, strict=True)]
        return self.missing


class Faults:
    """The timing and detection faults of a `RigTruth` in one trial, each source on its own generator."""

    def __init__(self, truth: RigTruth):
        self.truth = truth
        self._timing = np.random.default_rng(truth.timing_seed) if truth.stamp_jitter else None
        self._misses = (BurstyMisses(truth.miss_rates, truth.miss_bursts, np.random.default_rng(truth.misses_seed))
                        if truth.miss_rates is not None else None)
        self._blob_rng = np.random.default_rng(truth.false_blob_seed) if truth.false_blob is not None else None
        self._blur_rng = np.random.default_rng(truth.blur_seed) if truth.exposure else None

    def frame(self, n: int) -> tuple[list[bool] | None, FalseBlob | None, bool, list[float] | None]:
        """This frame's draws, made every frame whatever happens so that each stream stays aligned with the
        frames: which cameras miss, the false blob and whether it beats a visible ball, each camera's blur
        fraction (of half the streak)."""
        missed = self._misses.step() if self._misses is not None else None
        blob = self.truth.false_blob
        blob_wins = blob is not None and float(self._blob_rng.random()) < blob.win
        blur = self._blur_rng.random(n).tolist() if self._blur_rng is not None else None
        return missed, blob, blob_wins, blur

    def stamped(self, frame: Frame) -> Frame:
        """The frame with the stamp the cameras' clock gives it: off by the clock offset, jittered."""
        t = self.truth
        stamp = frame.capture_time + t.clock_offset
        if self._timing is not None:
            stamp += t.stamp_jitter * float(self._timing.standard_normal())
        if stamp == frame.capture_time:
            return frame
        return Frame(stamp, frame.delivery_time,
                     tuple(Measurement(m.camera, m.u, m.v, stamp) for m in frame.detections))


class CameraRig:
    """The projected rig: true ball centre in, noisy delayed pixel detections out.

    Without a `truth` (world.camera_truth.RigTruth) the cameras are the calibrated ones with the calibrated lens
    and only the sensor's own noise (pixel noise, dropouts, outliers: `perception.*`, on `rng`). With one, the
    cameras are the true ones and its faults apply, each on its own generator, so `rng`'s draws never change."""

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator, truth: RigTruth | None = None):
        self.cfg = cfg
        self.truth = truth
        self.cameras = list(truth.cameras) if truth is not None else cameras_from_config(cfg)
        self.rng = rng
        self.period = 1.0 / cfg.rate
        self._origins = [c.position.copy() for c in self.cameras]
        # per camera as plain floats (rotation rows, position, focal, principal point, k1): four 3-vector
        # projections are cheaper in floats than as numpy calls on tiny arrays
        self._calib = [(*c.rotation.ravel().tolist(), *c.position.tolist(), c.focal, *c.centre, c.k1)
                       for c in self.cameras]
        self.faults = Faults(truth) if truth is not None else None
        #: whether `capture` needs the ball's true velocity (unsynchronised exposures, motion blur)
        self.wants_velocity = truth is not None and (truth.sync_offsets is not None or bool(truth.exposure))

    def capture(self, true_ball_pos, time: float, occluders: LineOfSight | None = None,
                true_ball_vel=None) -> Frame:
        """One exposure at ``time`` of the ball whose true centre is ``true_ball_pos`` (and velocity
        ``true_ball_vel``, needed if `wants_velocity`)."""
        cfg, rng = self.cfg, self.rng
        n = len(self.cameras)
        pos = np.asarray(true_ball_pos, dtype=float)
        draws = rng.random((n, 3)).tolist()
        noise = (rng.standard_normal((n, 2)) * cfg.pixel_noise).tolist()
        w, h = self.cameras[0].width, self.cameras[0].height
        outlier, lost = cfg.outlier_rate, cfg.outlier_rate + cfg.dropout_rate
        faults = self.faults
        missed, blob, blob_wins, blur = faults.frame(n) if faults is not None else (None, None, False, None)
        sync = self.truth.sync_offsets if faults is not None else None
        vel = None
        if self.wants_velocity:
            if true_ball_vel is None:
                raise ValueError("this rig's cameras are unsynchronised or blurred: capture needs the true ball "
                                 "velocity")
            vel = np.asarray(true_ball_vel, dtype=float)
        detections = []
        for k in range(n):
            d0, d1, d2 = draws[k]
            if d0 < outlier:
                # a false blob (a reflection, a shirt): anywhere in the image, and it replaces the ball
                detections.append(Measurement(k, d1 * w, d2 * h, time))
                continue
            pixel = None
            if d0 >= lost and not (missed is not None and missed[k]):
                # camera k exposes at time + its offset: it sees the ball there
                seen = pos if sync is None else pos + sync[k] * vel
                pixel = self._pixel(k, seen, vel, None if blur is None else blur[k], noise[k])
                if pixel is not None and occluders is not None and occluders.blocked(self._origins[k], seen):
                    pixel = None
            if blob is not None and blob.camera == k and (pixel is None or blob_wins):
                pixel = (blob.u, blob.v)
            if pixel is not None:
                detections.append(Measurement(k, pixel[0], pixel[1], time))
        delay = cfg.latency + cfg.latency_jitter * float(rng.random())
        frame = Frame(time, time + delay, tuple(detections))
        return frame if faults is None else faults.stamped(frame)

    def _pixel(self, k: int, ball: np.ndarray, vel: np.ndarray | None, blur: float | None, noise: list[float]
               ) -> tuple[float, float] | None:
        """Camera k's noisy pixel of the ball centre at `ball`, or None if behind it or outside the image."""
        r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z, cx, cy, cz, f, px, py, k1 = self._calib[k]
        bx, by, bz = ball.tolist()
        dx, dy, dz = bx - cx, by - cy, bz - cz
        z = r2x * dx + r2y * dy + r2z * dz
        if z <= 0:
            return None
        if k1 == 0.0 and blur is None:
            u = f * (r0x * dx + r0y * dy + r0z * dz) / z + px + noise[0]
            v = f * (r1x * dx + r1y * dy + r1z * dz) / z + py + noise[1]
        else:
            x, y = (r0x * dx + r0y * dy + r0z * dz) / z, (r1x * dx + r1y * dy + r1z * dz) / z
            s = 1.0 + k1 * (x * x + y * y)
            u, v = f * x * s + px, f * y * s + py
            if blur is not None:
                # the blob centre moves along the streak the ball draws during the exposure: by blur x half of it
                vx, vy, vz = vel.tolist()
                zdot = r2x * vx + r2y * vy + r2z * vz
                xdot = ((r0x * vx + r0y * vy + r0z * vz) - x * zdot) / z
                ydot = ((r1x * vx + r1y * vy + r1z * vz) - y * zdot) / z
                sdot = 2.0 * k1 * (x * xdot + y * ydot)
                reach = 0.5 * blur * self.truth.exposure * f
                u += reach * (xdot * s + x * sdot)
                v += reach * (ydot * s + y * sdot)
            u += noise[0]
            v += noise[1]
        w, h = self.cameras[k].width, self.cameras[k].height
        if not (0.0 <= u < w and 0.0 <= v < h):
            return None
        return u, v


class DelayLine:
    """Frames in flight between the cameras and the brain, released in delivery order."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Frame]] = []
        self._count = 0

    def push(self, frame: Frame) -> None:
        heapq.heappush(self._heap, (frame.delivery_time, self._count, frame))
        self._count += 1

    def pop_ready(self, now: float) -> list[Frame]:
        """The frames whose delivery time has come, in delivery order (at most control ticks: none)."""
        heap = self._heap
        if not heap or heap[0][0] > now + 1e-12:
            return []
        out = []
        while heap and heap[0][0] <= now + 1e-12:
            out.append(heapq.heappop(heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)


def make_rig(cfg: Config, rng: np.random.Generator, truth: RigTruth | None = None):
    """The rig the configuration asks for: projected (fast) or rendered (`perception.rendered`); with `truth`
    (world.camera_truth) the cameras are the true ones, with their timing and detection faults."""
    if cfg.perception.rendered:
        from wam_tt.world.rendered_cameras import RenderedRig  # lazily: it needs an OpenGL context

        return RenderedRig(cfg.perception, rng, truth)
    return CameraRig(cfg.perception, rng, truth)
