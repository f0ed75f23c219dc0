"""Loading the one Go1 model file, and the documented simplifications training applies at load time.

`load_model("full")` is the model as written (elliptic cones, condim-6 feet, all collisions, torque motors);
the sim bridge runs it by default. `load_model("training")` applies, to the compiled model, the changes that
make batch simulation on two CPU cores affordable (Playground-style):

* pyramidal friction cones, Newton solver with at most 4 iterations and 5 line-search iterations (Playground
  uses 1, which relies on a warm start carried between steps; batch rollouts restart the solver cold every
  policy step, and 1 iteration then diverged within a second of standing);
* no self-collision: robot geoms only collide with the floor (contype 0, conaffinity 1); feet condim 3;
* the torque motors become position servos implementing the same PD law as the motor board,
  tau = kp (q* - q) - kd dq (dq* = 0, tau_ff = 0, which is what the policy sends), clamped to the
  torque limit. The control input is then the joint target q*, which lets MuJoCo run the 5 physics
  substeps of one policy step in C.

Runtimes that apply the motor-board law themselves (the sim bridge, the hardware emulator) undo the last point
with `to_torque_motors`; `place_lying` is their lying-on-the-floor start.

`load_model(..., terrain=True)` adds a height field geom `terrain` beside the floor, both with contacts (a
caller turns one off, see impaired_loco.train.terrain; a geom compiled without contacts gets none when they are
turned on later): a grid of TERRAIN_TILES x TERRAIN_TILES periods of
TERRAIN_PERIOD m, which the training env keeps under the robot by moving it whole periods. Every env's model
then has the same structure and a height field small enough to copy a thousand times (10,201 points).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import motor_torque

ASSET_DIR: Path = Path(__file__).resolve().parent / "assets"
ROBOT_XML: Path = ASSET_DIR / "go1.xml"
SCENE_XML: Path = ASSET_DIR / "scene.xml"
VARIANTS: tuple[str, ...] = ("full", "training")
TERRAIN_GEOM: str = "terrain"
TERRAIN_PERIOD: float = 2.0  # m: the height field repeats itself after this distance along x and y
TERRAIN_TILES: int = 2  # periods along each axis: the robot stays within half a period of the centre
TERRAIN_CELLS: int = 50  # grid cells per period: 4 cm, finer than the 2.3 cm foot radius needs to feel bumps
TERRAIN_MAX_HEIGHT: float = 0.1  # m: a height field value of 1 (the largest bump the env may draw)
TERRAIN_BASE: float = 0.05  # m of height field below its zero level


@dataclass(frozen=True)
class ModelIds:
    """Indices into a compiled model, looked up once by name."""

    trunk_body: int
    floor_geom: int
    foot_geoms: np.ndarray
    qpos_joints: np.ndarray  # qpos address of each hinge joint, robot order
    qvel_joints: np.ndarray  # dof address of each hinge joint, robot order
    sensor: dict[str, slice]  # sensor name -> slice into sensordata

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "ModelIds":
        qpos = np.array([model.joint(n).qposadr[0] for n in spec.JOINT_NAMES])
        qvel = np.array([model.joint(n).dofadr[0] for n in spec.JOINT_NAMES])
        sensors = {}
        for i in range(model.nsensor):
            adr, dim = int(model.sensor_adr[i]), int(model.sensor_dim[i])
            sensors[model.sensor(i).name] = slice(adr, adr + dim)
        return cls(
            trunk_body=model.body(spec.TRUNK_BODY).id,
            floor_geom=model.geom(spec.FLOOR_GEOM).id,
            foot_geoms=np.array([model.geom(n).id for n in spec.FOOT_NAMES]),
            qpos_joints=qpos,
            qvel_joints=qvel,
            sensor=sensors,
        )


def load_model(variant: str = "full", scene: bool = True, terrain: bool = False) -> mujoco.MjModel:
    """Compile the Go1 (on its floor when `scene`, with the `terrain` height field too) in one of `VARIANTS`.

    Raises:
        ValueError: for an unknown variant, or terrain without the scene.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown model variant '{variant}'; valid: {', '.join(VARIANTS)}")
    if terrain and not scene:
        raise ValueError("terrain needs the scene (its floor)")
    if terrain:
        model = _with_terrain(mujoco.MjSpec.from_file(str(SCENE_XML))).compile()
    else:
        model = mujoco.MjModel.from_xml_path(str(SCENE_XML if scene else ROBOT_XML))
    if variant == "training":
        apply_training_simplifications(model)
    return model


def _with_terrain(model_spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """The scene with the terrain height field (flat, colliding like the floor: callers shape it)."""
    points = TERRAIN_TILES * TERRAIN_CELLS + 1
    half = 0.5 * TERRAIN_TILES * TERRAIN_PERIOD
    model_spec.add_hfield(name=TERRAIN_GEOM, size=[half, half, TERRAIN_MAX_HEIGHT, TERRAIN_BASE], nrow=points,
                          ncol=points, userdata=[0.0] * (points * points))
    model_spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=TERRAIN_GEOM,
                                  material="groundplane")
    return model_spec


def apply_training_simplifications(model: mujoco.MjModel) -> None:
    """Apply, in place, the load-time simplifications described in the module docstring."""
    model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    model.opt.iterations = 4
    model.opt.ls_iterations = 5
    robot_geoms = model.geom_bodyid != 0  # the world's geoms (floor, terrain) are the ground
    model.geom_contype[robot_geoms] = 0
    model.geom_conaffinity[robot_geoms] = 1
    for name in spec.FOOT_NAMES:
        model.geom(name).condim = 3
    set_pd_servos(model, np.full(spec.NUM_JOINTS, spec.POLICY_KP), np.full(spec.NUM_JOINTS, spec.POLICY_KD))


def set_pd_servos(
    model: mujoco.MjModel,
    kp: np.ndarray,
    kd: np.ndarray,
    torque_limit: np.ndarray = spec.TORQUE_LIMIT,
) -> None:
    """Turn the 12 actuators into PD position servos: force = kp ctrl - kp q - kd dq, clamped to the limit.

    A zero kp and kd gives an actuator that produces no torque at all (the zero-torque fault).
    """
    model.actuator_gaintype[:] = mujoco.mjtGain.mjGAIN_FIXED
    model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
    model.actuator_gainprm[:, :] = 0.0
    model.actuator_biasprm[:, :] = 0.0
    model.actuator_gainprm[:, 0] = kp
    model.actuator_biasprm[:, 1] = -kp
    model.actuator_biasprm[:, 2] = -kd
    model.actuator_ctrllimited[:] = 0
    model.actuator_forcelimited[:] = 1
    model.actuator_forcerange[:, 0] = -torque_limit
    model.actuator_forcerange[:, 1] = torque_limit


def pd_torque(
    q_target: np.ndarray,
    dq_target: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    tau_ff: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    torque_limit: np.ndarray = spec.TORQUE_LIMIT,
) -> np.ndarray:
    """The Go1 motor board's law (impaired_loco.command.motor_torque), clamped to the torque limit."""
    return np.clip(motor_torque(q_target, dq_target, kp, kd, tau_ff, q, dq), -torque_limit, torque_limit)


def to_torque_motors(model: mujoco.MjModel) -> None:
    """Make the 12 actuators plain torque motors (ctrl = joint torque, N m), in place; undoes `set_pd_servos`.

    MuJoCo's own control and force clamps are switched off: the caller clamps with `pd_torque`, whose limit is
    LOCK_TORQUE_LIMIT on a locked joint, beyond the motor's range written in the model.
    """
    model.actuator_gaintype[:] = mujoco.mjtGain.mjGAIN_FIXED
    model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_NONE
    model.actuator_gainprm[:, :] = 0.0
    model.actuator_gainprm[:, 0] = 1.0
    model.actuator_biasprm[:, :] = 0.0
    model.actuator_ctrllimited[:] = 0
    model.actuator_forcelimited[:] = 0


def place_lying(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Put the robot at rest in LYING_JOINT_POS, trunk level, 1 mm above the lowest height without contact.

    The height is found by bisection on `data.ncon`. MuJoCo reports a contact once geoms are within their margin
    (1 mm in go1.xml), so the lowest point ends up 2 mm above the floor, and the robot settles onto it in the
    first physics steps. Resets everything else in `data` (time, velocities).
    """
    qpos_joints = ModelIds.of(model).qpos_joints
    mujoco.mj_resetData(model, data)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[qpos_joints] = spec.LYING_JOINT_POS
    low, high = 0.0, 2.0 * spec.DEFAULT_TRUNK_HEIGHT  # m: no contact at `high`, contact at `low`
    for _ in range(30):  # 0.56 m / 2^30: well below a micrometre
        data.qpos[2] = 0.5 * (low + high)
        mujoco.mj_forward(model, data)
        low, high = (low, data.qpos[2]) if data.ncon == 0 else (data.qpos[2], high)
    data.qpos[2] = high + 1e-3
    mujoco.mj_forward(model, data)


def reset_to_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Put the robot in the home keyframe (standing pose, at rest)."""
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
