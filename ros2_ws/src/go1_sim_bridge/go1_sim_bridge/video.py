"""Offscreen video of the simulation, rendered on its own thread so that the physics keeps real time.

The physics thread hands over only the pose (qpos) of every N-th step; the video thread renders it with
mujoco.Renderer (on a headless machine MUJOCO_GL=osmesa, about 0.1-0.3 s a frame on a CPU) and writes it.
When rendering falls behind, poses are dropped rather than queued: each frame keeps its sim time, so PNG file
names and GIF frame durations stay true to sim time even when the frame rate drops.

Writers (from what the environment has: Pillow, no imageio/ffmpeg): a directory of PNG frames
`frame_<n>_<sim ms>.png`, or an animated `.gif` written when the recorder closes. For an mp4, convert the PNG
frames, e.g. `ffmpeg -framerate 25 -pattern_type glob -i 'frame_*.png' out.mp4`.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from impaired_loco import robot_spec as spec

# Poses waiting for the renderer; beyond this the newest is dropped (rendering is the slow part).
QUEUE_DEPTH: int = 4
# The tracking camera follows the trunk from behind and to the side.
CAMERA_DISTANCE: float = 1.2  # m
CAMERA_AZIMUTH: float = 135.0  # deg
CAMERA_ELEVATION: float = -20.0  # deg
# The model has no meshes: the robot is drawn by its collision primitives, in geom group 3 (hidden by default).
ROBOT_GEOM_GROUP: int = 3


class VideoRecorder:
    """Renders every `every_n_steps`-th physics step to `path` (a directory of PNGs, or a .gif)."""

    def __init__(self, model: mujoco.MjModel, path: str, every_n_steps: int, width: int, height: int) -> None:
        self.path = Path(path)
        self.every_n_steps = every_n_steps
        self._model = model
        self._size = (width, height)
        self._gif = self.path.suffix == ".gif"
        (self.path.parent if self._gif else self.path).mkdir(parents=True, exist_ok=True)
        self._queue: queue.Queue[tuple[float, np.ndarray] | None] = queue.Queue(QUEUE_DEPTH)
        self._gif_frames: list[tuple[float, Image.Image]] = []
        self.frames_written = 0
        self.frames_dropped = 0
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="video", daemon=True)
        self._thread.start()

    def offer(self, step: int, sim_time: float, qpos: np.ndarray) -> None:
        """Called by the physics thread after every step; keeps the pose of every N-th step."""
        if step % self.every_n_steps or self.error is not None:
            return
        try:
            self._queue.put_nowait((sim_time, qpos.copy()))
        except queue.Full:
            self.frames_dropped += 1

    def close(self) -> None:
        """Render what is queued, stop the thread and, for a GIF, write the file."""
        while self._thread.is_alive():  # a thread that stopped on an error no longer empties the queue
            try:
                self._queue.put(None, timeout=0.1)
                break
            except queue.Full:
                continue
        self._thread.join()
        if self._gif and self._gif_frames:
            times = [t for t, _ in self._gif_frames]
            # Each frame lasts until the next one (sim time); the last one as long as one nominal period.
            period = self.every_n_steps * spec.PHYSICS_DT
            durations = [max(1, round(1000 * (b - a))) for a, b in zip(times, times[1:])] + [round(1000 * period)]
            first, *rest = (img for _, img in self._gif_frames)
            try:
                first.save(self.path, save_all=True, append_images=rest, duration=durations, loop=0)
            except OSError as err:  # disk full, the path taken: say so, as a frame that cannot be written does
                self.error = f"video not written: {err}"

    def _run(self) -> None:
        # The GL context belongs to the thread that creates it: create the renderer here, not in __init__.
        width, height = self._size
        try:
            renderer = mujoco.Renderer(self._model, height=height, width=width)
        except Exception as err:  # no GL backend (e.g. MUJOCO_GL=osmesa without libosmesa6)
            self.error = f"cannot render offscreen: {err}"
            return
        data = mujoco.MjData(self._model)
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        camera.trackbodyid = self._model.body(spec.TRUNK_BODY).id
        camera.distance, camera.azimuth, camera.elevation = CAMERA_DISTANCE, CAMERA_AZIMUTH, CAMERA_ELEVATION
        options = mujoco.MjvOption()
        options.geomgroup[ROBOT_GEOM_GROUP] = 1
        try:
            while (item := self._queue.get()) is not None:
                sim_time, qpos = item
                data.qpos[:] = qpos
                mujoco.mj_kinematics(self._model, data)
                mujoco.mj_comPos(self._model, data)  # the tracking camera looks at the trunk's subtree centre of mass
                renderer.update_scene(data, camera, scene_option=options)
                image = Image.fromarray(renderer.render())
                if self._gif:
                    # Palette images are a third of the size of RGB ones: the GIF is held in memory until close.
                    self._gif_frames.append((sim_time, image.quantize(colors=256)))
                else:
                    image.save(self.path / f"frame_{self.frames_written:06d}_{round(sim_time * 1000):09d}.png")
                self.frames_written += 1
        except Exception as err:  # disk full, bad path: stop recording, keep simulating
            self.error = f"video recording stopped: {err}"
        finally:
            renderer.close()
