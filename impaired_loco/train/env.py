"""Vectorized MuJoCo Go1 environment with random joint masking (the trainer sees only this VecEnv).

A batch of envs is stepped by one persistent `mujoco.rollout.Rollout` over a list of per-env `MjModel`
copies: each env owns its model, so friction, restitution substitute, added mass, motor strength and the
joint fault are plain writes into that env's arrays, with no recompilation and no penalty per variant.
One policy step is `CONTROL_DECIMATION` physics steps run in C; the action latency is expressed inside those
substeps (the first `latency` substeps still see the previous target).

Transfer: besides friction and restitution, every episode draws the joint dynamics (damping up to 2 N m s/rad,
armature, dry friction), per-joint motor-board kp/kd errors, a payload with a centre-of-mass offset, sensor
biases, foot-force noise and dropout; a share of the envs have the condim-6 feet of the model as written
instead of the training variant's condim 3, and a share of those its elliptic friction cones too. Faults may end
mid-episode, after which the joint is healthy again and the status label returns to normal.

Commands: every command the paper's robot took (Table II: rotation in place at up to 3.46 rad/s, forward at up to
1.35 m/s), each kind with its own share of the draws (see EnvConfig), within `command_ranges`, which the exported
bundle records and the runtime clamps to.

Terrain (impaired_loco.train.terrain): a share of the episodes walks on a slope (gravity tilted) or on uneven
ground (a random height field); heights (falls, foot clearance, the critic's trunk height) are above the ground
under the point. The actor stays blind: its observation has no terrain in it, and the trunk height enters only
the critic.

Restitution: MuJoCo has no restitution coefficient. A restitution e in [0, 0.4] is mapped to the foot contact
damping ratio zeta = -ln(e) / sqrt(pi^2 + ln(e)^2) of a mass-spring-damper (e = 0 -> zeta = 1), which is
what the privileged observation reports as `restitution`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch
from mujoco import rollout

from impaired_loco import gait
from impaired_loco import model as go1
from impaired_loco import observation as obs_mod
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.train import rewards, scenarios, terrain

NUM_MASK_CLASSES: int = spec.NUM_JOINTS + 1
# This episode's dynamics draws, for the teacher and the critic (never the deployed policy), each as
# (value - centre) / scale: joint damping (N m s/rad), armature (x the model's), dry friction (N m), kp and kd
# gain (x nominal), payload (kg), the trunk's CoM shift (m, 3 axes). Means over the joints. Without them neither
# the teacher's latent nor the critic can tell a stiff joint from a loose one (a fine-tune without them drifted to
# 1.13 m/s on a 1.0 m/s command at the model's damping of 0.1; they did not cure that, see joint_damping_range).
DYNAMICS_CENTRE = np.array([1.0, 1.15, 0.3, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
DYNAMICS_SCALE = np.array([1.0, 0.35, 0.3, 0.2, 0.3, 2.0, 0.01, 0.01, 0.01])
DYNAMICS_DIM: int = DYNAMICS_CENTRE.size
# The trunk's linear velocity (trunk frame, m/s) ends e_t: the student must then estimate it from the history,
# and the actor tracks a commanded speed on an estimate of its own instead of on leg motion alone. Without it a
# policy randomized over damping, friction, payload and latency walked the average of those worlds: 1.16 m/s on
# the 1.0 m/s command at the model's nominal dynamics (go1_fault_aware_t2, iteration 650; docs/training.md).
PRIV_DIM: int = 2 + NUM_MASK_CLASSES + 1 + DYNAMICS_DIM + 3  # friction, restitution, mask, locked, dynamics, v
CRITIC_EXTRA_DIM: int = PRIV_DIM + 1  # + trunk height


@dataclass
class EnvConfig:
    num_envs: int = 1024
    episode_length_s: float = 20.0
    nthread: int = 2
    seed: int = 0
    # Commands (vx, vy m/s; yaw rate rad/s), the one source of the bundle's `command_ranges`: the paper's robot
    # turned in place at up to 3.46 rad/s (Table II) and the bundles walk up to 1.5 m/s.
    # Each draw is one kind: fast forward (near the evaluation's 1 m/s), slow forward (with some turning: the
    # 0.4 m/s + 0.3 rad/s evaluation under every fault), turning in place (no linear command, a large yaw rate),
    # sideways, standing still, or anywhere in the ranges (the rest, with every combination). Why the slow share:
    # with uniform draws about 1 command in 12 was slow forward, and under hip faults the policy nearly stopped at
    # 0.4 m/s (go1_fault_aware_t5). Why the turning and sideways shares: with +-0.5 rad/s and +-0.3 m/s drawn
    # only in the uniform third, the shipped bundles reached half of a 0.5 rad/s turn and 0.18 of 0.3 m/s.
    command_ranges: tuple[tuple[float, float], ...] = ((-1.0, 1.5), (-0.5, 0.5), (-3.5, 3.5))
    forward_focus_range: tuple[float, float] = (0.7, 1.5)  # m/s, U()
    forward_focus_prob: float = 0.3
    slow_focus_range: tuple[float, float] = (0.2, 0.6)  # m/s, U()
    slow_focus_prob: float = 0.15
    focus_lateral: float = 0.06  # m/s, U(-v, v) beside fast and slow forward
    focus_yaw: float = 0.6  # rad/s, U(-w, w) beside fast and slow forward
    turn_in_place_prob: float = 0.15
    turn_in_place_range: tuple[float, float] = (0.3, 3.5)  # rad/s, |yaw rate| U(), either sign
    lateral_focus_prob: float = 0.1
    lateral_focus_range: tuple[float, float] = (0.1, 0.5)  # m/s, |vy| U(), either sign; vx and yaw as focus_*
    command_resample_s: float = 10.0
    reset_velocity: float = 0.3  # m/s, U(-v, v) trunk velocity at reset
    zero_command_prob: float = 0.1  # standing still, also under a fault
    # Terrain: share of episodes on a slope or uneven ground (0: flat only, and no height field in the models).
    terrain_share: float = 0.3
    terrain_rough_fraction: float = 0.5  # of those on uneven ground (the rest on a plain slope)
    terrain_max_slope_deg: float = 10.0  # U(0, max): the paper's outdoor runs crossed gentle slopes
    terrain_max_rough_slope_deg: float = 5.0  # U(0, max) under uneven ground
    terrain_max_roughness: float = 0.05  # m, U(0, max), peak to peak: a lawn's bumps, a few centimetres
    # Domain randomization.
    friction_range: tuple[float, float] = (0.2, 1.25)  # U(), foot friction; the robustness grid goes down to 0.2
    restitution_range: tuple[float, float] = (0.0, 0.4)  # U(), mapped to contact damping ratio
    added_mass_range: tuple[float, float] = (-1.0, 3.0)  # kg of payload on the trunk, U()
    com_offset: float = 0.04  # m, U(-c, c) per axis: where the payload sits relative to the trunk's CoM
    motor_strength_range: tuple[float, float] = (0.9, 1.1)  # x kp and kd per joint, U()
    kp_error_range: tuple[float, float] = (0.85, 1.15)  # x kp per joint on top of strength: motor-board errors
    kd_error_range: tuple[float, float] = (0.7, 1.3)  # x kd per joint
    # None keeps the model's value (nominal evaluations).
    # N m s/rad per episode, every joint (model: 0.1), log-uniform: a uniform draw put the policy's tuning point near
    # its mean of 1.0 (1.12 m/s at 0.1, 0.98 at 1.0 on the 1.0 m/s command); log-uniform puts it near 0.3.
    joint_damping_range: tuple[float, float] | None = (0.05, 2.0)
    armature_scale_range: tuple[float, float] = (0.8, 1.5)  # x the model's reflected rotor inertia
    joint_friction_range: tuple[float, float] | None = (0.0, 0.6)  # N m dry friction (frictionloss) per joint (model: 0.2)
    # Share of envs with the feet of the model as written: condim 6 (torsional and rolling friction) instead of the
    # training variant's condim 3 (see use_full_contact). Only for model_variant "training"; "full" is the model
    # as written (elliptic cones, self-collisions, its own solver settings).
    full_contact_share: float = 0.5
    # Share of all envs (taken from the condim-6 ones) whose friction cones are also the model's own: elliptic, with
    # its solver settings (use_elliptic_cones); at 0.5 every condim-6 env has the contact model as written. Why:
    # under FR_thigh locked at joint damping 1.0 the go1_fault_aware_t8 student left the grid's 0.25 RMSE limit in
    # 2 % of episodes with pyramidal cones and in 38 % with elliptic ones, the rest of the model alike
    # (docs/training.md, "The friction cone").
    elliptic_cone_share: float = 0.5
    model_variant: str = "training"
    max_latency_substeps: int = 5  # latency U{0..5} physics steps = 0..20 ms
    # Observe the state U{0..k} physics steps before the policy step's end, drawn per env and step: a node that
    # samples the newest state a bridge published, as the ROS stack's does (0-4 ms old). 0: the end.
    max_state_age_substeps: int = 0
    push_interval_s: float = 8.0
    push_velocity: float = 0.5  # m/s, U(-v, v) added to the trunk's horizontal velocity
    # Observation noise (uniform, +-), in physical units.
    noise_joint_pos: float = 0.01
    noise_joint_vel: float = 1.5
    noise_gyro: float = 0.2
    noise_quat: float = 0.02
    # Per-episode sensor biases (U(-b, b)) and foot-force corruption.
    bias_joint_pos: float = 0.02  # rad per joint: encoder offset after calibration
    bias_gyro: float = 0.05  # rad/s per axis
    bias_tilt: float = 0.03  # rad about x and y: IMU mounting error
    noise_foot_force: float = 0.3  # relative, U(1 - n, 1 + n) per reading
    foot_force_dropout: float = 0.05  # probability that a foot's reading is 0 for one step
    # Random joint masking.
    masking: bool = True
    p_onset_at_reset: float = 0.5
    lock_random_angle_prob: float = 0.5  # when the fault starts at reset: lock at a random angle
    lock_angle_span: tuple[float, float, float] = (0.3, 0.5, 0.5)  # rad around the default, per joint type
    fault_end_prob: float = 0.3  # share of faults that end within the episode (the joint recovers)
    fault_duration_range: tuple[float, float] = (1.0, 6.0)  # s, U(), of a fault that ends
    adaptive_faults: float = 0.5  # share of fault episodes drawn by difficulty (scenarios.FaultSampler); 0: uniform


DIVERGED_SPEED: float = 10.0  # m/s of trunk velocity: no Go1 moves this fast, a diverging simulation does


def nominal_env_config(**overrides: object) -> EnvConfig:
    """The model as built, no randomization beyond friction and restitution: what evaluations start from."""
    values = dict(
        added_mass_range=(0.0, 0.0), com_offset=0.0, motor_strength_range=(1.0, 1.0), kp_error_range=(1.0, 1.0),
        kd_error_range=(1.0, 1.0), joint_damping_range=None, armature_scale_range=(1.0, 1.0),
        joint_friction_range=None, full_contact_share=0.0, elliptic_cone_share=0.0, bias_joint_pos=0.0, bias_gyro=0.0,
        bias_tilt=0.0, noise_foot_force=0.0, foot_force_dropout=0.0, fault_end_prob=0.0, push_interval_s=1e6,
        reset_velocity=0.0, terrain_share=0.0,
    )
    values.update(overrides)
    return EnvConfig(**values)


def log_uniform(rng: np.random.Generator, low: float, high: float, size: int | None = None) -> np.ndarray | float:
    """Draws whose logarithm is uniform: as many between 0.05 and 0.2 as between 0.5 and 2.0."""
    return np.exp(rng.uniform(np.log(low), np.log(high), size))


def terrain_config(cfg: EnvConfig) -> terrain.TerrainConfig:
    """The terrain draws of an env config."""
    return terrain.TerrainConfig(cfg.terrain_share, cfg.terrain_rough_fraction, cfg.terrain_max_slope_deg,
                                 cfg.terrain_max_rough_slope_deg, cfg.terrain_max_roughness)


def restitution_to_damping_ratio(e: np.ndarray) -> np.ndarray:
    """Contact damping ratio whose bounce has coefficient of restitution e (e = 0 gives 1: no bounce)."""
    log_e = np.log(np.clip(e, 1e-12, 0.99))
    return np.where(e <= 0.0, 1.0, np.minimum(1.0, -log_e / np.sqrt(np.pi**2 + log_e**2)))


@dataclass
class _Buffers:
    state: np.ndarray
    command: np.ndarray
    episode_step: np.ndarray
    mask: np.ndarray  # current mask id (0 before onset)
    scenario_mask: np.ndarray
    scenario_mode: np.ndarray
    onset_step: np.ndarray
    end_step: np.ndarray  # step at which the fault ends (-1: never)
    lock_angle: np.ndarray
    friction: np.ndarray
    restitution: np.ndarray
    target: np.ndarray
    latency: np.ndarray
    air_time: np.ndarray
    last_contact: np.ndarray
    push_countdown: np.ndarray
    kp_gain: np.ndarray  # (N, 12) x POLICY_KP this episode (strength and board error)
    kd_gain: np.ndarray
    bias_q: np.ndarray  # (N, 12) rad
    bias_gyro: np.ndarray  # (N, 3)
    bias_rot: np.ndarray  # (N, 2) rad, IMU tilt about x, y
    dynamics: np.ndarray  # (N, DYNAMICS_DIM), normalized as DYNAMICS_CENTRE / DYNAMICS_SCALE say
    track_sq: np.ndarray  # (N,) sum of squared horizontal velocity errors while the episode's fault is in force
    track_steps: np.ndarray  # (N,) steps summed in track_sq
    sensordata: np.ndarray = field(default=None)


class Go1MaskingEnv:
    """rsl_rl-style VecEnv: `get_observations()`, `step(actions)` -> (obs, rewards, dones, extras)."""

    def __init__(self, cfg: EnvConfig, level: int = scenarios.NUM_LEVELS - 1) -> None:
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.num_actions = spec.NUM_JOINTS
        self.dt = spec.CONTROL_DT
        self.max_episode_length = int(round(cfg.episode_length_s / self.dt))
        self.level = level
        self.rng = np.random.default_rng(cfg.seed)
        self.fault_sampler = (scenarios.FaultSampler(adaptive=cfg.adaptive_faults)
                              if cfg.masking and cfg.adaptive_faults > 0 else None)
        with_terrain = cfg.terrain_share > 0.0
        self.base_model = _load_env_model(cfg.model_variant, with_terrain)
        self.ids = go1.ModelIds.of(self.base_model)
        self.models = [_load_env_model(cfg.model_variant, with_terrain) for _ in range(self.num_envs)]
        shares = (cfg.full_contact_share, cfg.elliptic_cone_share) if cfg.model_variant == "training" else (0.0, 0.0)
        n_full, n_elliptic = (int(round(share * self.num_envs)) for share in shares)
        if not 0 <= n_elliptic <= n_full:
            raise ValueError(f"elliptic_cone_share ({cfg.elliptic_cone_share}) must be in [0, full_contact_share "
                             f"({cfg.full_contact_share})]: elliptic cones go on condim-6 feet")
        for m in self.models[:n_full]:
            use_full_contact(m)
        as_written = go1.load_model("full", terrain=with_terrain) if n_elliptic else None
        for m in self.models[:n_elliptic]:
            use_elliptic_cones(m, as_written)
        self._base_dof_damping = self.base_model.dof_damping.copy()
        self._base_armature = self.base_model.dof_armature.copy()
        self._base_frictionloss = self.base_model.dof_frictionloss.copy()
        self._trunk_ipos = self.base_model.body_ipos[self.ids.trunk_body].copy()
        self.datas = [mujoco.MjData(self.base_model) for _ in range(cfg.nthread)]
        self.runner = rollout.Rollout(nthread=cfg.nthread)
        self.physics_s = 0.0  # wall time inside the rollout (MuJoCo's C), the training's own physics ceiling
        self.physics_cpu_s = 0.0  # the process's CPU time inside it (MuJoCo's threads): less stretched by a loaded machine
        self.nstate = mujoco.mj_stateSize(self.base_model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._qpos = slice(1, 1 + self.base_model.nq)
        self._qvel = slice(1 + self.base_model.nq, 1 + self.base_model.nq + self.base_model.nv)
        self.pipeline = obs_mod.ObservationPipeline(self.num_envs)
        self.terrain = terrain.TerrainBatch(self.models, terrain_config(cfg), self.rng)
        self._home = self._home_state()
        self._trunk_mass = float(self.base_model.body_mass[self.ids.trunk_body])
        self._kp = np.full((self.num_envs, spec.NUM_JOINTS), spec.POLICY_KP)
        self._kd = np.full((self.num_envs, spec.NUM_JOINTS), spec.POLICY_KD)
        n = self.num_envs
        self.buf = _Buffers(
            state=np.tile(self._home, (n, 1)),
            command=np.zeros((n, 3)),
            episode_step=np.zeros(n, dtype=np.int64),
            mask=np.zeros(n, dtype=np.int64),
            scenario_mask=np.zeros(n, dtype=np.int64),
            scenario_mode=np.zeros(n, dtype=np.int64),
            onset_step=np.full(n, -1, dtype=np.int64),
            end_step=np.full(n, -1, dtype=np.int64),
            lock_angle=np.zeros(n),
            friction=np.zeros(n),
            restitution=np.zeros(n),
            target=np.tile(spec.DEFAULT_JOINT_POS, (n, 1)),
            latency=np.zeros(n, dtype=np.int64),
            air_time=np.zeros((n, spec.NUM_LEGS)),
            last_contact=np.zeros((n, spec.NUM_LEGS), dtype=bool),
            push_countdown=np.zeros(n, dtype=np.int64),
            kp_gain=np.ones((n, spec.NUM_JOINTS)),
            kd_gain=np.ones((n, spec.NUM_JOINTS)),
            bias_q=np.zeros((n, spec.NUM_JOINTS)),
            bias_gyro=np.zeros((n, 3)),
            bias_rot=np.zeros((n, 2)),
            dynamics=np.zeros((n, DYNAMICS_DIM)),
            track_sq=np.zeros(n),
            track_steps=np.zeros(n, dtype=np.int64),
        )
        self._control = np.zeros((n, spec.CONTROL_DECIMATION, spec.NUM_JOINTS))
        self._state_out = np.zeros((n, spec.CONTROL_DECIMATION, self.nstate))
        self._sens_out = np.zeros((n, spec.CONTROL_DECIMATION, self.base_model.nsensordata))
        self._warmstart = np.zeros((n, self.base_model.nv))
        self.episode_length_buf = self.buf.episode_step
        self._obs = None
        # Evaluation pins every env's scenario (mask, mode, onset step, end step) and command ((3,) for all envs or
        # (N, 3)) instead of drawing them.
        self.fixed_scenarios: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.fixed_command: np.ndarray | None = None
        self.reset(np.arange(n), spread_episode_steps=True)
        self._simulate(np.tile(spec.DEFAULT_JOINT_POS, (n, 1)))
        self._obs = self._observe()

    # ------------------------------------------------------------------ setup and reset
    def _home_state(self) -> np.ndarray:
        data = mujoco.MjData(self.base_model)
        go1.reset_to_home(self.base_model, data)
        state = np.zeros(self.nstate)
        mujoco.mj_getState(self.base_model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        # Feet relative to the trunk in the home pose (trunk frame, yaw 0): where a reset looks for the ground.
        self._home_feet = data.geom_xpos[self.ids.foot_geoms] - data.qpos[:3]
        return state

    def _place_on_ground(self, env_ids: np.ndarray, state: np.ndarray) -> None:
        """Raise the home poses in `state` (rows of env_ids, trunk at its xy and yaw) so that no foot starts below
        the ground under it: on uneven ground the robot drops at most the bumps' height onto its feet."""
        qpos = state[:, self._qpos]
        yaw = 2.0 * np.arctan2(qpos[:, 6], qpos[:, 3])
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        fx, fy = self._home_feet[None, :, 0], self._home_feet[None, :, 1]
        feet = np.stack([qpos[:, None, 0] + c * fx - s * fy, qpos[:, None, 1] + s * fx + c * fy], axis=2)
        qpos[:, 2] += self.terrain.ground_height(feet, env_ids).max(axis=1)
        state[:, self._qpos] = qpos

    def height_above_ground(self, xyz: np.ndarray) -> np.ndarray:
        """Height (m) of world points ((N, 3) or (N, K, 3), one row per env) above the ground under them."""
        return xyz[..., 2] - self.terrain.ground_height(xyz[..., :2])

    def set_level(self, level: int) -> None:
        """Curriculum level for episodes that start from now on."""
        self.level = level

    def _draw_dynamics(self, i: int) -> None:
        """This episode's motor boards, joint dynamics and sensor biases of env i."""
        cfg, rng, m, b = self.cfg, self.rng, self.models[i], self.buf
        strength = rng.uniform(*cfg.motor_strength_range, size=spec.NUM_JOINTS)
        b.kp_gain[i] = strength * rng.uniform(*cfg.kp_error_range, size=spec.NUM_JOINTS)
        b.kd_gain[i] = strength * rng.uniform(*cfg.kd_error_range, size=spec.NUM_JOINTS)
        dofs = self.ids.qvel_joints
        damping, friction = cfg.joint_damping_range, cfg.joint_friction_range
        m.dof_damping[dofs] = (self._base_dof_damping[dofs] if damping is None
                               else log_uniform(rng, *damping))
        m.dof_armature[dofs] = self._base_armature[dofs] * rng.uniform(*cfg.armature_scale_range, spec.NUM_JOINTS)
        m.dof_frictionloss[dofs] = (self._base_frictionloss[dofs] if friction is None
                                    else rng.uniform(*friction, spec.NUM_JOINTS))
        b.bias_q[i] = rng.uniform(-cfg.bias_joint_pos, cfg.bias_joint_pos, spec.NUM_JOINTS)
        b.bias_gyro[i] = rng.uniform(-cfg.bias_gyro, cfg.bias_gyro, 3)
        b.bias_rot[i] = rng.uniform(-cfg.bias_tilt, cfg.bias_tilt, 2)
        for joint in range(spec.NUM_JOINTS):
            self._set_healthy_actuator(i, joint)

    def _set_healthy_actuator(self, i: int, joint: int) -> None:
        m, base, b = self.models[i], self.base_model, self.buf
        m.actuator_gainprm[joint] = base.actuator_gainprm[joint]
        m.actuator_biasprm[joint] = base.actuator_biasprm[joint]
        m.actuator_forcerange[joint] = base.actuator_forcerange[joint]
        m.actuator_gainprm[joint, 0] *= b.kp_gain[i, joint]
        m.actuator_biasprm[joint, 1] *= b.kp_gain[i, joint]
        m.actuator_biasprm[joint, 2] *= b.kd_gain[i, joint]
        self._kp[i, joint] = spec.POLICY_KP * b.kp_gain[i, joint]
        self._kd[i, joint] = spec.POLICY_KD * b.kd_gain[i, joint]

    def _end_fault(self, i: int) -> None:
        """Env i's fault ends now: the joint is healthy again, with this episode's motor board."""
        self._set_healthy_actuator(i, int(self.buf.scenario_mask[i]) - 1)
        self.buf.mask[i] = 0

    def _apply_fault(self, i: int) -> None:
        """Start env i's drawn fault now (at reset or mid-episode)."""
        joint = int(self.buf.scenario_mask[i]) - 1
        mode = int(self.buf.scenario_mode[i])
        m = self.models[i]
        if mode == FaultMode.ZERO_TORQUE:
            m.actuator_gainprm[joint, 0] = 0.0
            m.actuator_biasprm[joint, 1:3] = 0.0
        else:
            m.actuator_gainprm[joint, 0] = spec.LOCK_KP
            m.actuator_biasprm[joint, 1] = -spec.LOCK_KP
            m.actuator_biasprm[joint, 2] = -spec.LOCK_KD
            m.actuator_forcerange[joint] = (-spec.LOCK_TORQUE_LIMIT, spec.LOCK_TORQUE_LIMIT)
            q_now = self.buf.state[i, self._qpos][self.ids.qpos_joints[joint]]
            self.buf.lock_angle[i] = q_now
        self._kp[i, joint] = 0.0
        self._kd[i, joint] = 0.0
        self.buf.mask[i] = joint + 1

    def reset(self, env_ids: np.ndarray, spread_episode_steps: bool = False) -> None:
        if len(env_ids) == 0:
            return
        cfg, b, rng = self.cfg, self.buf, self.rng
        n = len(env_ids)
        state = np.tile(self._home, (n, 1))
        qpos = state[:, self._qpos]
        qvel = state[:, self._qvel]
        yaw = rng.uniform(-np.pi, np.pi, n)
        qpos[:, 3] = np.cos(yaw / 2)
        qpos[:, 6] = np.sin(yaw / 2)
        qpos[:, self.ids.qpos_joints] += rng.uniform(-0.1, 0.1, (n, spec.NUM_JOINTS))
        qvel[:, :3] = rng.uniform(-cfg.reset_velocity, cfg.reset_velocity, (n, 3))
        if self.fixed_scenarios is not None:
            masks, modes, onset, end = (a[env_ids].copy() for a in self.fixed_scenarios)
        elif cfg.masking:
            masks, modes, onset, end = scenarios.draw_scenarios(
                rng, n, self.level, self.max_episode_length, cfg.p_onset_at_reset, self.dt,
                cfg.fault_end_prob, cfg.fault_duration_range, self.fault_sampler,
            )
        else:
            masks, modes = np.zeros(n, np.int64), np.zeros(n, np.int64)
            onset, end = np.full(n, -1, np.int64), np.full(n, -1, np.int64)
        b.scenario_mask[env_ids], b.scenario_mode[env_ids], b.onset_step[env_ids] = masks, modes, onset
        b.end_step[env_ids] = end
        b.mask[env_ids] = 0
        b.friction[env_ids] = rng.uniform(*cfg.friction_range, n)
        b.restitution[env_ids] = rng.uniform(*cfg.restitution_range, n)
        damping = restitution_to_damping_ratio(b.restitution[env_ids])
        added_mass = rng.uniform(*cfg.added_mass_range, n)
        com_offset = rng.uniform(-cfg.com_offset, cfg.com_offset, (n, 3))
        for k, i in enumerate(env_ids):
            m = self.models[i]
            m.geom_friction[self.ids.foot_geoms, 0] = b.friction[i]
            m.geom_solref[self.ids.foot_geoms, 1] = damping[k]
            # A payload of mass p at offset c moves the trunk's CoM by p c / (M + p); a negative p (a lighter
            # robot) moves it the other way, as removing that mass from there would.
            total = self._trunk_mass + added_mass[k]
            m.body_mass[self.ids.trunk_body] = total
            m.body_ipos[self.ids.trunk_body] = self._trunk_ipos + added_mass[k] * com_offset[k] / total
            self._draw_dynamics(i)
            self._record_dynamics(i)
        # Locked at reset: half at the standing angle, half at a random angle near it.
        span = np.tile(np.array(cfg.lock_angle_span), spec.NUM_LEGS)
        for k, i in enumerate(env_ids):
            if onset[k] == 0:
                joint = masks[k] - 1
                if modes[k] == FaultMode.LOCKED and rng.random() < cfg.lock_random_angle_prob:
                    lo = max(spec.SAFE_POSITION_LOWER[joint], spec.DEFAULT_JOINT_POS[joint] - span[joint])
                    hi = min(spec.SAFE_POSITION_UPPER[joint], spec.DEFAULT_JOINT_POS[joint] + span[joint])
                    qpos[k, self.ids.qpos_joints[joint]] = rng.uniform(lo, hi)
        if self.terrain.enabled:
            self.terrain.draw(env_ids, rng)
            # On uneven ground, anywhere on the periodic field (every reset would start on the same bumps).
            rough = self.terrain.kind[env_ids] == terrain.ROUGH
            qpos[rough, :2] = rng.uniform(-0.5, 0.5, (int(rough.sum()), 2)) * go1.TERRAIN_PERIOD
            state[:, self._qpos] = qpos
            self._place_on_ground(env_ids, state)
        b.state[env_ids] = state
        for k, i in enumerate(env_ids):
            if onset[k] == 0:
                self._apply_fault(i)
        b.command[env_ids] = self._sample_commands(env_ids)
        b.episode_step[env_ids] = rng.integers(0, self.max_episode_length, n) if spread_episode_steps else 0
        b.target[env_ids] = spec.DEFAULT_JOINT_POS
        b.latency[env_ids] = rng.integers(0, cfg.max_latency_substeps + 1, n)
        b.air_time[env_ids] = 0.0
        b.track_sq[env_ids] = 0.0
        b.track_steps[env_ids] = 0
        b.last_contact[env_ids] = False
        b.push_countdown[env_ids] = rng.integers(1, int(cfg.push_interval_s / self.dt), n)
        self.pipeline.reset(env_ids)

    def _record_dynamics(self, i: int) -> None:
        m, b, dofs = self.models[i], self.buf, self.ids.qvel_joints
        raw = np.concatenate([
            [m.dof_damping[dofs].mean(), (m.dof_armature[dofs] / self._base_armature[dofs]).mean(),
             m.dof_frictionloss[dofs].mean(), b.kp_gain[i].mean(), b.kd_gain[i].mean(),
             m.body_mass[self.ids.trunk_body] - self._trunk_mass],
            m.body_ipos[self.ids.trunk_body] - self._trunk_ipos,
        ])
        b.dynamics[i] = (raw - DYNAMICS_CENTRE) / DYNAMICS_SCALE

    def pin_dynamics(self, joint_damping: np.ndarray | None = None, payload: np.ndarray | None = None,
                     friction: np.ndarray | None = None, latency_substeps: np.ndarray | None = None,
                     kp_scale: np.ndarray | None = None, slope_deg: np.ndarray | None = None,
                     slope_heading_deg: np.ndarray | None = None, roughness: np.ndarray | None = None) -> None:
        """Evaluation: overwrite this episode's draws with per-env values, arrays of num_envs (NaN keeps the draw).

        payload is kg on the trunk at its centre of mass; kp_scale multiplies every joint's kp (a motor-board
        gain error). Terrain (needs terrain_share > 0): slope_deg rising along slope_heading_deg from the robot's
        heading (0: uphill ahead, 180: downhill; default 0), roughness m peak to peak (0: a plain slope); the robot
        is set back on its feet above the new ground. Call after `restart`; a later reset draws again.
        """
        b = self.buf
        if slope_deg is not None or roughness is not None:
            self._pin_terrain(slope_deg, slope_heading_deg, roughness)
        for i in range(self.num_envs):
            m = self.models[i]
            if joint_damping is not None and np.isfinite(joint_damping[i]):
                m.dof_damping[self.ids.qvel_joints] = joint_damping[i]
            if payload is not None and np.isfinite(payload[i]):
                m.body_mass[self.ids.trunk_body] = self._trunk_mass + payload[i]
                m.body_ipos[self.ids.trunk_body] = self._trunk_ipos
            if friction is not None and np.isfinite(friction[i]):
                b.friction[i] = friction[i]
                m.geom_friction[self.ids.foot_geoms, 0] = friction[i]
            if latency_substeps is not None and np.isfinite(latency_substeps[i]):
                b.latency[i] = int(latency_substeps[i])
            if kp_scale is not None and np.isfinite(kp_scale[i]):
                b.kp_gain[i] = kp_scale[i]
                for joint in range(spec.NUM_JOINTS):
                    if b.mask[i] != joint + 1:
                        self._set_healthy_actuator(i, joint)
            self._record_dynamics(i)

    def _pin_terrain(self, slope_deg: np.ndarray | None, slope_heading_deg: np.ndarray | None,
                     roughness: np.ndarray | None) -> None:
        n = self.num_envs
        slope = np.full(n, np.nan) if slope_deg is None else np.asarray(slope_deg, dtype=np.float64)
        rough = np.full(n, np.nan) if roughness is None else np.asarray(roughness, dtype=np.float64)
        ids = np.flatnonzero(np.isfinite(slope) | np.isfinite(rough))
        if len(ids) == 0:
            return
        slope, rough = np.nan_to_num(slope[ids]), np.nan_to_num(rough[ids])
        relative = np.zeros(len(ids)) if slope_heading_deg is None else np.nan_to_num(np.asarray(slope_heading_deg)[ids])
        state = self.buf.state[ids]
        qpos = state[:, self._qpos]
        yaw = 2.0 * np.arctan2(qpos[:, 6], qpos[:, 3])
        kind = np.where(rough > 0.0, terrain.ROUGH, np.where(slope > 0.0, terrain.SLOPE, terrain.FLAT))
        self.terrain.set(ids, kind, np.deg2rad(slope), yaw + np.deg2rad(relative), rough,
                         self.rng.integers(0, terrain.NUM_PATTERNS, len(ids)))
        qpos[:, 2] = self._home[self._qpos][2]
        state[:, self._qpos] = qpos
        state[:, self._qvel] = 0.0
        self._place_on_ground(ids, state)
        self.buf.state[ids] = state

    def restart(self) -> None:
        """Reset every env now (evaluation: after pinning scenarios and commands) and observe."""
        self.reset(np.arange(self.num_envs))
        self._simulate(np.tile(spec.DEFAULT_JOINT_POS, (self.num_envs, 1)))
        self._obs = self._observe()

    def _sample_commands(self, env_ids: np.ndarray) -> np.ndarray:
        cfg, rng, n = self.cfg, self.rng, len(env_ids)
        if self.fixed_command is not None:
            fixed = np.asarray(self.fixed_command, dtype=np.float64)
            return fixed[env_ids].copy() if fixed.ndim == 2 else np.tile(fixed, (n, 1))
        cmd = np.stack([rng.uniform(lo, hi, n) for lo, hi in cfg.command_ranges], axis=1)
        kind = np.searchsorted(np.cumsum([cfg.forward_focus_prob, cfg.slow_focus_prob, cfg.turn_in_place_prob,
                                          cfg.lateral_focus_prob]), rng.random(n), side="right")
        focus = (kind <= 1) | (kind == 3)
        side = np.stack([rng.uniform(-1.0, 1.0, n) * cfg.focus_lateral, rng.uniform(-1.0, 1.0, n) * cfg.focus_yaw,
                         rng.uniform(-1.0, 1.0, n) * cfg.focus_lateral], axis=1)  # vy, yaw, vx of the focus kinds
        cmd[focus, 1:] = side[focus, :2]
        for k, span in ((0, cfg.forward_focus_range), (1, cfg.slow_focus_range)):
            cmd[kind == k, 0] = rng.uniform(*span, int(np.sum(kind == k)))
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        turning = kind == 2
        cmd[turning, :2] = 0.0
        cmd[turning, 2] = sign[turning] * rng.uniform(*cfg.turn_in_place_range, int(turning.sum()))
        lateral = kind == 3
        cmd[lateral, 0] = side[lateral, 2]
        cmd[lateral, 1] = sign[lateral] * rng.uniform(*cfg.lateral_focus_range, int(lateral.sum()))
        cmd[rng.random(n) < cfg.zero_command_prob] = 0.0
        low, high = np.array(cfg.command_ranges).T
        return np.clip(cmd, low, high)

    # ------------------------------------------------------------------ stepping
    def _simulate(self, target: np.ndarray) -> None:
        """Advance every env by one policy step; the first `latency` substeps still use the old target."""
        sub = np.arange(spec.CONTROL_DECIMATION)[None, :, None]
        late = sub < self.buf.latency[:, None, None]
        self._control[:] = np.where(late, self.buf.target[:, None, :], target[:, None, :])
        # Each thread's MjData is shared by many envs: without an explicit warm start, an env's first substep
        # would start the solver from whichever env that thread ran before, which made some envs explode.
        t0, c0 = time.perf_counter(), time.process_time()
        self.runner.rollout(
            self.models, self.datas, self.buf.state, self._control,
            nstep=spec.CONTROL_DECIMATION, initial_warmstart=self._warmstart,
            state=self._state_out, sensordata=self._sens_out, skip_checks=True,
        )
        self.physics_s += time.perf_counter() - t0
        self.physics_cpu_s += time.process_time() - c0
        self.buf.state[:] = self._state_out[:, -1]
        self.buf.sensordata = self._sens_out[:, -1]
        self.buf.target[:] = target

    def _sensor(self, name: str) -> np.ndarray:
        return self.buf.sensordata[:, self.ids.sensor[name]]

    def _observed_state(self, aged: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(state, sensordata) an observation reads: the policy step's last physics step, or, for the envs in
        `aged` and with max_state_age_substeps, one drawn up to that many physics steps earlier."""
        b, k = self.buf, self.cfg.max_state_age_substeps
        if aged is None or k == 0:
            return b.state, b.sensordata
        age = self.rng.integers(0, k + 1, self.num_envs) * aged
        rows, sub = np.arange(self.num_envs), spec.CONTROL_DECIMATION - 1 - age
        return self._state_out[rows, sub], self._sens_out[rows, sub]

    def _observe(self, aged: np.ndarray | None = None) -> np.ndarray:
        cfg, rng, n = self.cfg, self.rng, self.num_envs
        state, sensordata = self._observed_state(aged)
        qpos, qvel = state[:, self._qpos], state[:, self._qvel]
        b = self.buf

        def sensor(name: str) -> np.ndarray:
            return sensordata[:, self.ids.sensor[name]]

        q = qpos[:, self.ids.qpos_joints] + b.bias_q + rng.uniform(-cfg.noise_joint_pos, cfg.noise_joint_pos, (n, 12))
        dq = qvel[:, self.ids.qvel_joints] + rng.uniform(-cfg.noise_joint_vel, cfg.noise_joint_vel, (n, 12))
        gyro = sensor("imu_gyro") + b.bias_gyro + rng.uniform(-cfg.noise_gyro, cfg.noise_gyro, (n, 3))
        quat = _tilt_quat(self.terrain.imu_quat(qpos[:, 3:7]), b.bias_rot) + rng.uniform(-cfg.noise_quat, cfg.noise_quat, (n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        force = np.stack([sensor(f"{f}_force")[:, 0] for f in spec.FOOT_NAMES], axis=1)
        if cfg.noise_foot_force > 0.0 or cfg.foot_force_dropout > 0.0:
            force = force * rng.uniform(1.0 - cfg.noise_foot_force, 1.0 + cfg.noise_foot_force, force.shape)
            force[rng.random(force.shape) < cfg.foot_force_dropout] = 0.0
        return self.pipeline.observe(q, dq, gyro, quat, force, self.buf.command)

    def privileged(self) -> np.ndarray:
        """e_t = [friction, restitution, one-hot mask id (0 normal, k joint k-1), locked flag, dynamics,
        trunk linear velocity (trunk frame)]."""
        b = self.buf
        onehot = np.eye(NUM_MASK_CLASSES)[b.mask]
        locked = ((b.mask > 0) & (b.scenario_mode == FaultMode.LOCKED)).astype(np.float64)
        return np.concatenate([b.friction[:, None], b.restitution[:, None], onehot, locked[:, None], b.dynamics,
                               self._sensor("trunk_linvel")], axis=1)

    def _critic_extras(self) -> np.ndarray:
        height = self.height_above_ground(self.buf.state[:, self._qpos][:, :3])[:, None]
        return np.concatenate([self.privileged(), height], axis=1)

    def get_observations(self) -> dict[str, torch.Tensor]:
        """obs (N, OBS_DIM), history (N, H, OBS_DIM), priv (N, PRIV_DIM), critic (N, OBS_DIM + extras), status (N,)."""
        return {
            "obs": torch.from_numpy(self._obs),
            "history": torch.from_numpy(self.pipeline.history.copy()),
            "priv": torch.from_numpy(self.privileged().astype(np.float32)),
            "critic": torch.from_numpy(np.concatenate([self._obs, self._critic_extras()], axis=1).astype(np.float32)),
            "status": torch.from_numpy(self.buf.mask.copy()),
        }

    def step(self, actions: torch.Tensor) -> tuple[dict, torch.Tensor, torch.Tensor, dict]:
        b, cfg = self.buf, self.cfg
        action = np.clip(actions.detach().numpy().astype(np.float64), -obs_mod.ACTION_CLIP, obs_mod.ACTION_CLIP)
        # Action masking (the paper's Eq. 2): the impaired joint's action is zeroed before it reaches the robot.
        impaired = b.mask > 0
        joint = np.where(impaired, b.mask - 1, 0)
        applied = action.copy()
        applied[impaired, joint[impaired]] = 0.0
        target = obs_mod.action_to_target(applied)
        locked = impaired & (b.scenario_mode == FaultMode.LOCKED)
        target[locked, joint[locked]] = b.lock_angle[locked]
        last_action = self.pipeline.last_action.copy()
        self.pipeline.record_action(action)
        self._push()
        self._simulate(target)
        b.episode_step += 1

        qpos, qvel = b.state[:, self._qpos], b.state[:, self._qvel]
        q, dq = qpos[:, self.ids.qpos_joints], qvel[:, self.ids.qvel_joints]
        gravity = obs_mod.projected_gravity(self.terrain.imu_quat(qpos[:, 3:7]))  # true gravity, on a slope too
        force = np.stack([self._sensor(f"{f}_force")[:, 0] for f in spec.FOOT_NAMES], axis=1)
        contact = force > spec.FOOT_CONTACT_FORCE
        first_contact = contact & ~b.last_contact & (b.air_time > 0)
        b.air_time += self.dt
        air_at_touchdown = b.air_time * first_contact
        b.air_time[contact] = 0.0
        b.last_contact[:] = contact
        foot_pos = np.stack([self._sensor(f"{f}_pos") for f in spec.FOOT_NAMES], axis=1)
        foot_vel = np.stack([self._sensor(f"{f}_vel") for f in spec.FOOT_NAMES], axis=1)
        healthy = np.ones((self.num_envs, spec.NUM_JOINTS))
        healthy[impaired, joint[impaired]] = 0.0
        torque = np.clip(self._kp * (target - q) - self._kd * dq, -spec.TORQUE_LIMIT, spec.TORQUE_LIMIT) * healthy
        phase = self.pipeline.phase  # already advanced: the clock of the next observation
        inputs = rewards.RewardInputs(
            command=b.command, base_lin_vel=self._sensor("trunk_linvel"), base_ang_vel=self._sensor("imu_gyro"),
            gravity=gravity, torques=torque, action=action, last_action=last_action,
            joint_pos_error=(q - spec.DEFAULT_JOINT_POS) * healthy, first_contact=first_contact,
            air_time=air_at_touchdown, foot_force=force, foot_vel_xy=np.linalg.norm(foot_vel[..., :2], axis=2),
            foot_height=self.height_above_ground(foot_pos), desired_contact=gait.desired_contact(phase),
            swing_progress=gait.swing_progress(phase),
        )
        reward, parts = rewards.compute(inputs, normal=b.mask == 0, dt=self.dt)

        fell = (self.height_above_ground(qpos[:, :3]) < spec.FALL_HEIGHT) | (gravity[:, 2] > -np.cos(spec.FALL_TILT))
        # A diverging simulation reaches absurd speeds a step or two before its state turns non-finite; the
        # evaluation counted one such step as 21 m/s of tracking error instead of a fall.
        unstable = ~np.isfinite(b.state).all(axis=1) | (np.abs(inputs.base_lin_vel) > DIVERGED_SPEED).any(axis=1)
        fell |= unstable
        reward = np.where(fell, rewards.TERMINATION_PENALTY, reward)
        time_out = b.episode_step >= self.max_episode_length
        done = fell | time_out
        in_force = (b.mask > 0) | (b.scenario_mask == 0)
        b.track_sq += np.where(in_force, np.sum((b.command[:, :2] - inputs.base_lin_vel[:, :2]) ** 2, axis=1), 0.0)
        b.track_steps += in_force

        # Mid-episode onsets, command resampling, resets.
        starting = (b.onset_step > 0) & (b.episode_step == b.onset_step) & ~done
        for i in np.flatnonzero(starting):
            self._apply_fault(i)
        ending = (b.end_step > 0) & (b.episode_step == b.end_step) & (b.mask > 0) & ~done
        for i in np.flatnonzero(ending):
            self._end_fault(i)
        resample = (b.episode_step % int(cfg.command_resample_s / self.dt) == 0) & ~done
        if resample.any():
            b.command[resample] = self._sample_commands(np.flatnonzero(resample))
        reset_ids = np.flatnonzero(done)
        self._score_episodes(reset_ids, fell)
        if self.terrain.enabled:
            xy = slice(self._qpos.start, self._qpos.start + 2)
            b.state[:, xy] += self.terrain.wrap(b.state[:, xy])
        level_at_step = self.level
        # A reset env observes its new pose with the sensor readings of its last step (gyro, foot force) for
        # this one observation; the next step's physics refreshes them.
        self.reset(reset_ids)
        self._obs = self._observe(aged=~done)
        extras = {
            "time_outs": torch.from_numpy(time_out & ~fell),
            "log": {f"reward/{k}": float(v.mean()) for k, v in parts.items()},
            "fell": fell,
            "level": level_at_step,
        }
        return self.get_observations(), torch.from_numpy(reward.astype(np.float32)), torch.from_numpy(done), extras

    def _score_episodes(self, env_ids: np.ndarray, fell: np.ndarray) -> None:
        """Tell the fault sampler how the episodes ending now went (those that reached their fault)."""
        b = self.buf
        if self.fault_sampler is None or self.fixed_scenarios is not None:
            return
        ids = env_ids[b.track_steps[env_ids] > 0]
        errors = np.sqrt(b.track_sq[ids] / b.track_steps[ids])
        errors[fell[ids]] = self.fault_sampler.fall_error
        self.fault_sampler.update(scenarios.condition_index(b.scenario_mask[ids], b.scenario_mode[ids]), errors)

    def _push(self) -> None:
        b = self.buf
        b.push_countdown -= 1
        push = b.push_countdown <= 0
        if push.any():
            n = int(push.sum())
            qvel = b.state[:, self._qvel]
            qvel[push, :2] += self.rng.uniform(-self.cfg.push_velocity, self.cfg.push_velocity, (n, 2))
            b.state[:, self._qvel] = qvel
            b.push_countdown[push] = int(self.cfg.push_interval_s / self.dt)

    def close(self) -> None:
        self.runner.close()


def _load_env_model(variant: str, with_terrain: bool = False) -> mujoco.MjModel:
    """The model an env steps: either variant with the 12 actuators as PD servos (the law the motor board runs)."""
    model = go1.load_model(variant, terrain=with_terrain)
    if variant != "training":
        go1.set_pd_servos(model, np.full(spec.NUM_JOINTS, spec.POLICY_KP), np.full(spec.NUM_JOINTS, spec.POLICY_KD))
    return model


def use_full_contact(model: mujoco.MjModel) -> None:
    """Give a training-variant model the condim-6 feet of go1.xml (torsional and rolling friction).

    The cones stay pyramidal: elliptic cones under the training solver's 4 Newton iterations diverged (half of
    128 envs fell within 3 s of walking, with QACC warnings), while pyramidal condim-6 feet stay stable
    (use_elliptic_cones gives a share the model's cones with the model's solver settings). In normal walking
    the gap between the variants is the feet's contact dimension (the full model with condim-3 feet tracks as
    well as the training variant); under a locked thigh the cone is a second one.
    """
    for name in spec.FOOT_NAMES:
        model.geom(name).condim = 6


def use_elliptic_cones(model: mujoco.MjModel, as_written: mujoco.MjModel) -> None:
    """Give a training-variant model the friction cones of the model as written, with the solver settings they
    need: elliptic cones under the training variant's 4 Newton iterations diverged; under the model's own (100,
    line search 50) a step of 256 envs costs about 12 % more than with pyramidal cones."""
    model.opt.cone = as_written.opt.cone
    model.opt.iterations = as_written.opt.iterations
    model.opt.ls_iterations = as_written.opt.ls_iterations


def _tilt_quat(quat_wxyz: np.ndarray, rot_xy: np.ndarray) -> np.ndarray:
    """quat composed with a small body-frame rotation about x then y (an IMU mounted slightly crooked)."""
    half = 0.5 * rot_xy
    cx, sx, cy, sy = np.cos(half[:, 0]), np.sin(half[:, 0]), np.cos(half[:, 1]), np.sin(half[:, 1])
    # q_x * q_y with q_x = (cx, sx, 0, 0), q_y = (cy, 0, sy, 0).
    r = np.stack([cx * cy, sx * cy, cx * sy, sx * sy], axis=1)
    w1, x1, y1, z1 = quat_wxyz.T
    w2, x2, y2, z2 = r.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)
