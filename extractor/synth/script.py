"""The disassembly as a timeline: when the hand reaches, grips, pulls and carries each part,
where the hand-held camera is, and how the light changes. Pure numpy, seeded, no GL.

Times here are SIMULATION frames ``j`` of the disassembly (j = 0: assembled object). The
written video plays them in reverse (see ``extractor.synth.generate``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from extractor.synth.model import Removal, SynthPart

UP = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class Difficulty:
    name: str
    drift_deg: float
    shake_deg: float
    blur: float  # share of a frame the shutter is open (motion blur), 0 = none
    noise_sigma: float
    light_change: float  # depth of the strongest lighting change (0..1)
    cut: bool


DIFFICULTIES = {
    "easy": Difficulty("easy", 5.0, 0.0, 0.0, 0.008, 0.08, False),
    "medium": Difficulty("medium", 8.0, 0.25, 0.5, 0.018, 0.25, False),
    "hard": Difficulty("hard", 11.0, 0.6, 0.9, 0.035, 0.45, True),
}


@dataclass
class StepTiming:
    """Simulation frames of one part's removal (inclusive starts, exclusive ends)."""

    removal: Removal
    reach0: int
    grip0: int
    pull0: int  # first frame the part is off its seat; pull0 - 1 is its last frame in place
    carry0: int
    end: int
    grasp_w: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class CameraShot:
    azimuth_rad: float
    elevation_rad: float
    distance_m: float


@dataclass
class Script:
    n_frames: int
    fps: float
    steps: list[StepTiming]
    shots: list[tuple[int, CameraShot]]  # (first simulation frame, shot)
    center_w: np.ndarray
    radius_m: float
    table_y: float
    light_az_rad: float
    light_events: list[tuple[int, float, tuple[float, float, float]]]  # (frame, depth, tint)
    difficulty: Difficulty
    rng_phases: np.ndarray
    # the author's camera moves ("follow"): (simulation frame, azimuth_rad, elevation_rad)
    # keys eased between; empty for a camera that only drifts around the first shot
    camera_keys: list[tuple[int, float, float]] = field(default_factory=list)
    # where the arm comes from: beside the lens ("lens", the drifting camera's operator) or
    # from the image side the part is on ("side", the author who turns to each step)
    arm: str = "lens"

    # -- camera ------------------------------------------------------------------------
    def shot_at(self, j: int) -> CameraShot:
        shot = self.shots[0][1]
        for start, s in self.shots:
            if j >= start:
                shot = s
        return shot

    def camera_pose(self, j: int) -> np.ndarray:
        """World-to-camera 4x4 (OpenCV axes) at simulation frame j."""
        t = j / self.fps
        ph = self.rng_phases
        d = self.difficulty
        shot = self.shot_at(j)
        drift = np.radians(d.drift_deg)
        az0, el0 = self._framing(j)
        # a cut moves the camera by its shot's offset from the first shot
        az0 += shot.azimuth_rad - self.shots[0][1].azimuth_rad
        el0 += shot.elevation_rad - self.shots[0][1].elevation_rad
        az = az0 + drift * (np.sin(2 * np.pi * t / 17.0 + ph[0])
                                         + 0.5 * np.sin(2 * np.pi * t / 6.3 + ph[1]))
        el = el0 + 0.4 * drift * np.sin(2 * np.pi * t / 11.0 + ph[2])
        dist = shot.distance_m * (1.0 + 0.05 * np.sin(2 * np.pi * t / 9.0 + ph[3]))
        eye = self.center_w + dist * np.array([np.cos(el) * np.cos(az), np.sin(el),
                                               np.cos(el) * np.sin(az)])
        target = self.center_w + 0.02 * np.array([np.sin(t / 3.0 + ph[4]), 0.0,
                                                  np.cos(t / 4.0 + ph[5])])
        T = look_at(eye, target)
        if d.shake_deg > 0:
            amp = np.radians(d.shake_deg)
            w = np.array([sum(np.sin(2 * np.pi * f * t + ph[6 + 3 * k + i])
                              for k, f in enumerate((1.3, 2.9, 4.7))) for i in range(3)])
            T = _rot(amp * w / 2.0) @ T
        return T

    def _framing(self, j: int) -> tuple[float, float]:
        """The camera's azimuth and elevation before drift and shake at frame j."""
        keys = self.camera_keys
        if not keys:
            first = self.shots[0][1]
            return first.azimuth_rad, first.elevation_rad
        if j <= keys[0][0]:
            return keys[0][1], keys[0][2]
        for (j0, a0, e0), (j1, a1, e1) in itertools.pairwise(keys):
            if j < j1:
                s = smooth01((j - j0) / max(j1 - j0, 1))
                return a0 + s * (a1 - a0), e0 + s * (e1 - e0)
        return keys[-1][1], keys[-1][2]

    # -- light -------------------------------------------------------------------------
    def light(self, j: int) -> tuple[np.ndarray, float, np.ndarray]:
        """(direction towards the light in world, intensity, tint rgb) at frame j."""
        t = j / self.fps
        a = self.light_az_rad + 0.3 * np.sin(t / 7.0)
        direction = np.array([np.cos(a), 1.6, np.sin(a)])
        intensity = 1.0 + 0.04 * np.sin(2 * np.pi * t / 5.0 + self.rng_phases[15])
        tint = np.ones(3)
        for frame, depth, rgb in self.light_events:
            # a lamp switched or a cloud: a 0.5 s ramp to the new level that stays
            s = np.clip((j - frame) / (0.5 * self.fps), 0.0, 1.0)
            s = s * s * (3 - 2 * s)
            intensity *= 1.0 - depth * s
            tint = tint * (1.0 + s * (np.asarray(rgb) - 1.0))
        return direction / np.linalg.norm(direction), float(intensity), tint


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    f = target - eye
    f = f / np.linalg.norm(f)
    x = np.cross(f, up)
    x = x / np.linalg.norm(x)
    y = np.cross(f, x)  # OpenCV: y points down in the image
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, f])
    T[:3, 3] = -T[:3, :3] @ eye
    return T


def _rot(w: np.ndarray) -> np.ndarray:
    """4x4 rotation by the rotation vector w (Rodrigues)."""
    theta = float(np.linalg.norm(w))
    T = np.eye(4)
    if theta < 1e-12:
        return T
    k = w / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    T[:3, :3] = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K
    return T


def grasp_point(part: SynthPart, direction: np.ndarray, bbox_min: np.ndarray,
                bbox_max: np.ndarray) -> np.ndarray:
    """Where the fingers close: the middle of the part's leading face along its direction.

    A part that leaves downwards (into the table) is reached from the side, at its height.
    """
    v = part.vertices
    c = 0.5 * (v.min(axis=0) + v.max(axis=0))
    lead = float((v @ direction).max() - c @ direction)
    if direction @ UP < -0.3:
        return np.array([c[0], v[:, 1].max(), c[2]])
    return c + direction * lead * 0.9


CAMERAS = ("drift", "follow")
TURN_DEG_PER_FRAME = 1.5  # the follow camera's mean speed while it turns to the next step


def _step_view(part: SynthPart, center: np.ndarray, radius: float, az_now: float,
               el_base: float) -> tuple[float, float]:
    """Where an author would hold the camera to show this part's seat: where it is unless
    the part is on the far side, else a three-quarter view from the part's side (the nearer
    of the two); from above for a part in the middle (a steering wheel in the cabin). Small
    parts (screws) are not worth a turn."""
    v = part.vertices
    c = 0.5 * (v.min(axis=0) + v.max(axis=0))
    off = c - center
    if part.small:
        return az_now, el_base
    if float(np.hypot(off[0], off[2])) < 0.2 * radius:
        return az_now, max(el_base, np.radians(52.0))
    side = float(np.arctan2(off[2], off[0]))
    if abs(_wrap(side - az_now)) <= np.radians(90.0):
        return az_now, el_base
    options = [side + np.radians(45.0), side - np.radians(45.0)]
    az = min(options, key=lambda a: abs(_wrap(a - az_now)))
    return az_now + _wrap(az - az_now), el_base


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def build_script(parts: list[SynthPart], plan: list[Removal], difficulty: Difficulty,
                 rng: np.random.Generator, fps: float, camera: str = "drift") -> Script:
    """``camera``: "drift" holds one framing (a camera on a tripod or in a steady hand);
    "follow" turns, between steps, to where the next part is seen best, as an author filming
    a tutorial does, waiting for the turn before the hand reaches in."""
    all_v = np.vstack([p.vertices for p in parts])
    lo, hi = all_v.min(axis=0), all_v.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    by_id = {p.id: p for p in parts}
    j = int(0.8 * fps)  # the finished object alone at the end of the video
    steps: list[StepTiming] = []
    views: list[tuple[float, float]] = []
    keys: list[tuple[int, float, float]] = []  # (frame, azimuth, elevation) of the turns
    if camera == "follow":
        # drawn from a child generator: the main stream (and so every "drift" video) stays
        # as it was
        az_now = float(np.random.default_rng(rng.integers(1 << 31)).uniform(0, 2 * np.pi))
        el_base = np.radians(36.0)
        for r in plan:
            views.append(_step_view(by_id[r.part_id], center, radius, az_now, el_base))
            az_now = views[-1][0]
    for n_step, r in enumerate(plan):
        part = by_id[r.part_id]
        speed = (1.0 if part.small else 0.8) * rng.uniform(0.85, 1.15)
        reach = round((0.35 if part.small else 0.5) * fps / speed)
        grip = round((0.15 if part.small else 0.22) * fps / speed)
        pull = round(np.clip(r.distance_m / 0.35, 0.25, 0.7) * fps / speed)
        carry = round((0.35 if part.small else 0.45) * fps / speed)
        if views and n_step > 0:
            # the camera turns with no hand in view, then the hand reaches in
            turn = np.degrees(max(abs(views[n_step][0] - views[n_step - 1][0]),
                                  abs(views[n_step][1] - views[n_step - 1][1])))
            if turn > 0.0:
                turn_frames = int(np.ceil(turn / TURN_DEG_PER_FRAME))
                keys.append((j, *views[n_step - 1]))
                j += turn_frames
                keys.append((j, *views[n_step]))
        st = StepTiming(r, j, j + reach, j + reach + grip, j + reach + grip + pull,
                        j + reach + grip + pull + carry)
        st.grasp_w = grasp_point(part, np.asarray(r.direction), lo, hi)
        steps.append(st)
        j = st.end
    n_frames = j + int(0.5 * fps)  # the empty table at the start of the video
    az0 = rng.uniform(0, 2 * np.pi)
    if views:
        keys.insert(0, (0, *views[0]))
        az0 = views[0][0]
    el0 = np.radians(rng.uniform(28.0, 42.0))
    dist0 = radius / np.tan(np.radians(30.0)) / rng.uniform(0.62, 0.75)
    shots = [(0, CameraShot(az0, el0, dist0))]
    if difficulty.cut and len(steps) >= 3:
        k = int(rng.integers(len(steps) // 3, max(len(steps) // 3 + 1, 2 * len(steps) // 3)))
        jump = np.radians(rng.uniform(50.0, 100.0)) * rng.choice([-1.0, 1.0])
        shots.append((steps[k].reach0, CameraShot(az0 + jump, el0 + np.radians(
            rng.uniform(-6.0, 8.0)), dist0 * rng.uniform(0.88, 1.12))))
    events: list[tuple[int, float, tuple[float, float, float]]] = []
    if difficulty.light_change > 0:
        frame = int(rng.integers(n_frames // 4, max(n_frames // 4 + 1, 3 * n_frames // 4)))
        warm = 1.0 + difficulty.light_change * 0.3
        events.append((frame, difficulty.light_change * rng.uniform(0.7, 1.0),
                       (warm, 1.0, 1.0 / warm)))
    return Script(n_frames, fps, steps, shots, center, radius, float(lo[1]),
                  float(rng.uniform(0, 2 * np.pi)), events, difficulty,
                  rng.uniform(0, 2 * np.pi, size=16), keys,
                  "side" if camera == "follow" else "lens")


def smooth01(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)
