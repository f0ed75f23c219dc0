"""Terrain for a batch of envs: flat floor, gentle slopes and uneven ground (a random height field, on a slope
too), drawn per episode; and the ground height under any point, which falls, the foot clearance reward and the
critic's trunk height read (the actor never does: the policy stays blind).

A slope is gravity tilted, not the floor: MuJoCo computes the pose of the world's geoms once per MjData, and the
rollout shares one MjData among many envs' models, so a tilted floor cannot differ per env, while `opt.gravity`
can. For a robot on an unbounded plane the two are the same physics; what a robot on a real slope senses (the
IMU's orientation relative to true gravity) is `imu_quat` of the MuJoCo trunk orientation. The frame the env
works in is the slope's: heights are along its normal, the trunk's velocity is in its own frame as before.

Uneven ground is the height field geom of `impaired_loco.model.load_model(terrain=True)` (the floor's contacts
off): periodic (period TERRAIN_PERIOD, TERRAIN_TILES periods across, centred on the origin), so `wrap` can move
the robot back by whole periods onto the same ground, and it never walks off the field's edge; each model keeps
a copy of only 10,201 points.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from impaired_loco import model as go1
from impaired_loco import robot_spec as spec

FLAT, SLOPE, ROUGH = 0, 1, 2
KIND_NAMES: tuple[str, ...] = ("flat", "slope", "rough")
NUM_PATTERNS: int = 8  # height field patterns drawn once per env batch; an episode picks one and an amplitude
BUMP_LENGTH: float = 0.15  # m: correlation length of the bumps (about a foot's step)
GRAVITY: float = 9.81  # m/s^2, as in go1.xml (MuJoCo's default)


def periodic_pattern(rng: np.random.Generator, cells: int = go1.TERRAIN_CELLS,
                     period: float = go1.TERRAIN_PERIOD, length: float = BUMP_LENGTH) -> np.ndarray:
    """(cells, cells) smooth random heights in [0, 1] that wrap around (low-pass filtered white noise)."""
    k = np.fft.fftfreq(cells, d=period / cells)  # cycles per m
    kx, ky = np.meshgrid(k, k)
    spectrum = np.fft.fft2(rng.normal(size=(cells, cells))) * np.exp(-0.5 * (2 * np.pi * length) ** 2 * (kx**2 + ky**2))
    field = np.real(np.fft.ifft2(spectrum))
    return (field - field.min()) / max(field.max() - field.min(), 1e-12)


def tiled(pattern: np.ndarray, tiles: int = go1.TERRAIN_TILES) -> np.ndarray:
    """The height field grid of `tiles` x `tiles` periods: (tiles * cells + 1) points a side, the last row and
    column repeating the first (MuJoCo's grid includes both edges)."""
    grid = np.tile(pattern, (tiles, tiles))
    return np.concatenate([grid, grid[:1]], axis=0)[:, list(range(grid.shape[1])) + [0]]


def up_vector(angle: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(N, 3) true up in the slope's frame for a slope of `angle` rising along `heading` (rad)."""
    return np.stack([np.sin(angle) * np.cos(heading), np.sin(angle) * np.sin(heading), np.cos(angle)], axis=1)


def level_quat(angle: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz rotations from the slope's frame to the level world's (true up -> z)."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    axis = np.stack([np.sin(heading), -np.cos(heading), np.zeros_like(heading)], axis=1)
    return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], axis=1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of (N, 4) wxyz quaternions."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)


@dataclass(frozen=True)
class TerrainConfig:
    """What `TerrainBatch.draw` draws (the env's config fields of the same names, see EnvConfig)."""

    share: float = 0.0  # of episodes off the flat floor; 0: the models have no height field
    rough_fraction: float = 0.5  # of those on uneven ground (the rest on a plain slope)
    max_slope_deg: float = 10.0  # U(0, max) on a plain slope
    max_rough_slope_deg: float = 5.0  # U(0, max) under uneven ground
    max_roughness: float = 0.05  # m, U(0, max): peak-to-peak height of the bumps


class TerrainBatch:
    """Per-env terrain, written into each env's model (gravity, height field, which ground has contacts)."""

    def __init__(self, models: list[mujoco.MjModel], cfg: TerrainConfig, rng: np.random.Generator) -> None:
        self.models, self.cfg = models, cfg
        n = len(models)
        self.enabled = cfg.share > 0.0
        self.kind = np.zeros(n, dtype=np.int64)
        self.angle = np.zeros(n)
        self.heading = np.zeros(n)
        self.roughness = np.zeros(n)
        self.pattern = np.zeros(n, dtype=np.int64)
        self.level = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))  # level_quat of each env
        if not self.enabled:
            return
        base = models[0]
        self.floor = base.geom(spec.FLOOR_GEOM).id
        self.geom = base.geom(go1.TERRAIN_GEOM).id
        self.half = float(base.hfield_size[base.hfield(go1.TERRAIN_GEOM).id, 0])
        self.patterns = np.stack([periodic_pattern(rng) for _ in range(NUM_PATTERNS)])
        self._floor_contact = (int(base.geom_contype[self.floor]), int(base.geom_conaffinity[self.floor]))
        for m in models:  # flat until drawn
            m.geom_contype[self.geom], m.geom_conaffinity[self.geom] = 0, 0

    def draw(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        """This episode's terrain for `env_ids`: flat, a slope, or uneven ground on a gentler slope."""
        if not self.enabled or len(env_ids) == 0:
            return
        cfg, n = self.cfg, len(env_ids)
        off = rng.random(n) < cfg.share
        rough = off & (rng.random(n) < cfg.rough_fraction)
        kind = np.where(rough, ROUGH, np.where(off, SLOPE, FLAT))
        max_angle = np.where(rough, cfg.max_rough_slope_deg, cfg.max_slope_deg) * off
        angle = np.deg2rad(rng.uniform(0.0, 1.0, n) * max_angle)
        heading = rng.uniform(-np.pi, np.pi, n)
        roughness = rng.uniform(0.0, cfg.max_roughness, n) * rough
        self.set(env_ids, kind, angle, heading, roughness, rng.integers(0, NUM_PATTERNS, n))

    def set(self, env_ids: np.ndarray, kind: np.ndarray, angle: np.ndarray, heading: np.ndarray,
            roughness: np.ndarray, pattern: np.ndarray) -> None:
        """Write a terrain into the models: kind, slope angle and the heading it rises along (rad, the slope
        frame's), roughness (m, peak to peak) and pattern index, one each per env of `env_ids`."""
        if not self.enabled:
            raise ValueError("terrain needs EnvConfig.terrain.share > 0 (the models carry no height field)")
        roughness = np.asarray(roughness, dtype=np.float64)
        if np.any(roughness > go1.TERRAIN_MAX_HEIGHT) or np.any(roughness < 0.0):
            raise ValueError(f"roughness must be in [0, {go1.TERRAIN_MAX_HEIGHT}] m")
        self.kind[env_ids], self.angle[env_ids], self.heading[env_ids] = kind, angle, heading
        self.roughness[env_ids], self.pattern[env_ids] = roughness * (kind == ROUGH), pattern
        self.level[env_ids] = level_quat(angle, heading)
        gravity = -GRAVITY * up_vector(np.asarray(angle, dtype=np.float64), np.asarray(heading, dtype=np.float64))
        for k, i in enumerate(env_ids):
            m = self.models[i]
            on_field = kind[k] == ROUGH
            m.opt.gravity[:] = gravity[k]
            m.geom_contype[self.geom], m.geom_conaffinity[self.geom] = (1, 1) if on_field else (0, 0)
            m.geom_contype[self.floor], m.geom_conaffinity[self.floor] = (0, 0) if on_field else self._floor_contact
            if on_field:
                m.hfield_data[:] = (tiled(self.patterns[pattern[k]]) * (roughness[k] / go1.TERRAIN_MAX_HEIGHT)).ravel()

    def imu_quat(self, quat_wxyz: np.ndarray) -> np.ndarray:
        """The trunk's orientation relative to true gravity (what the IMU reports) from MuJoCo's (slope frame)."""
        return quat_mul(self.level, quat_wxyz) if self.enabled else quat_wxyz

    def wrap(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) whole periods to move each env's trunk by, back to within half a period of the field's centre
        (0 off uneven ground, where the position does not matter)."""
        shift = -go1.TERRAIN_PERIOD * np.round(xy / go1.TERRAIN_PERIOD)
        return shift * (self.kind == ROUGH)[:, None]

    def ground_height(self, xy: np.ndarray, env_ids: np.ndarray | None = None) -> np.ndarray:
        """Height of the ground under points `xy` ((N, K, 2) or (N, 2), slope frame), one row per env (all, or
        those of `env_ids`), in m; 0 off uneven ground. The height field is read bilinearly (MuJoCo's triangles
        differ by under a millimetre on bumps this smooth)."""
        squeeze = xy.ndim == 2
        pts = xy[:, None, :] if squeeze else xy
        out = np.zeros(pts.shape[:2])
        ids = np.arange(len(self.kind)) if env_ids is None else np.asarray(env_ids)
        rough = np.flatnonzero(self.kind[ids] == ROUGH)
        if len(rough):
            cells = go1.TERRAIN_CELLS
            u = (pts[rough, :, 0] + self.half) * cells / go1.TERRAIN_PERIOD
            v = (pts[rough, :, 1] + self.half) * cells / go1.TERRAIN_PERIOD
            c0, r0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
            fu, fv = u - c0, v - r0
            pat = self.patterns[self.pattern[ids[rough]]]  # (R, cells, cells)
            n_idx = np.arange(len(rough))[:, None]

            def at(row: np.ndarray, col: np.ndarray) -> np.ndarray:
                return pat[n_idx, row % cells, col % cells]

            h = ((1 - fu) * (1 - fv) * at(r0, c0) + fu * (1 - fv) * at(r0, c0 + 1)
                 + (1 - fu) * fv * at(r0 + 1, c0) + fu * fv * at(r0 + 1, c0 + 1))
            out[rough] = h * self.roughness[ids[rough]][:, None]
        return out[:, 0] if squeeze else out
