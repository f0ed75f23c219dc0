"""Offscreen video: PNG frames named by sim time, and a GIF, rendered off the physics thread; a file error is one
line, not a traceback (issue 25: every disk and file error one line)."""

import os
import time

import pytest
import rclpy
from PIL import Image
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from go1_sim_bridge.sim_bridge_node import SimBridgeNode
from go1_sim_bridge.simulator import Go1Simulator
from go1_sim_bridge.video import VideoRecorder
from impaired_loco_ros.node_main import StartupError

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


def test_a_gif_that_cannot_be_written_is_an_error_not_a_traceback(tmp_path):
    path = tmp_path / "run.gif"
    sim = Go1Simulator("training", "standing")
    video = VideoRecorder(sim.model, str(path), every_n_steps=1, width=64, height=48)
    state, _ = sim.step()
    video.offer(state.step, state.time, sim.data.qpos)
    path.mkdir()  # the file's place taken (as a full disk would refuse it): the GIF cannot be written at close
    video.close()
    assert video.error is not None and video.error.startswith("video not written:"), video.error


@pytest.mark.parametrize("video_path", ["frames", "run.gif"])
def test_a_video_folder_that_cannot_be_made_stops_the_start_in_one_line(tmp_path, video_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")  # a file where the folder would go (root writes anywhere, so no permission test)
    path = blocker / "sub" / video_path
    context = Context()
    rclpy.init(context=context, domain_id=0, signal_handler_options=SignalHandlerOptions.NO)
    try:
        with pytest.raises(StartupError) as info:
            SimBridgeNode(context=context, parameter_overrides=[Parameter("video_path", value=str(path))])
        assert str(info.value).startswith(f"video_path '{path}': cannot create its folder"), info.value
        assert "\n" not in str(info.value)
    finally:
        rclpy.try_shutdown(context=context)
