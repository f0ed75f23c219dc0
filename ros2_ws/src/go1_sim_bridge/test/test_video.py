"""Offscreen video: PNG frames named by sim time, and a GIF, rendered off the physics thread."""

import os
import time

import pytest
from PIL import Image

from go1_sim_bridge.simulator import Go1Simulator
from go1_sim_bridge.video import VideoRecorder

pytestmark = pytest.mark.skipif(
    not (os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY")),
    reason="no GL backend: set MUJOCO_GL=osmesa (scripts/env.sh does on headless machines)",
)


def _record(path, steps=30, every=10):
    sim = Go1Simulator("training", "standing")
    video = VideoRecorder(sim.model, str(path), every_n_steps=every, width=64, height=48)
    for _ in range(steps):
        state, _ = sim.step()
        video.offer(state.step, state.time, sim.data.qpos)
        # Give the renderer time, so that no frame is dropped in this test.
        deadline = time.monotonic() + 10.0
        while video.frames_written < state.step // every and video.error is None and time.monotonic() < deadline:
            time.sleep(0.01)
    video.close()
    assert video.error is None, video.error
    return video


def test_png_frames(tmp_path):
    video = _record(tmp_path / "frames")
    files = sorted(p.name for p in (tmp_path / "frames").iterdir())
    # Steps 10, 20, 30 at 4 ms: sim times 40, 80, 120 ms.
    assert files == ["frame_000000_000000040.png", "frame_000001_000000080.png", "frame_000002_000000120.png"]
    assert video.frames_written == 3 and video.frames_dropped == 0
    assert Image.open(tmp_path / "frames" / files[0]).size == (64, 48)


def test_gif(tmp_path):
    _record(tmp_path / "run.gif")
    gif = Image.open(tmp_path / "run.gif")
    assert gif.n_frames == 3 and gif.size == (64, 48)
    assert gif.info["duration"] == 40  # ms between frames: 10 steps of 4 ms
