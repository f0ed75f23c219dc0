"""trial_report: what a recorded trial shows.

Run as `trial_report BAG` or `python -m impaired_loco_recording.trial_report BAG`.

From a bag of trial_recorder it computes, and prints:
  * forward-velocity tracking RMSE (odom twist linear.x, trunk frame, vs /cmd_vel linear.x held between messages
    and clamped to the bundle's vx range, as the policy node clamps it) in steady state, from SETTLE_S after each
    change of the command, before and after each fault onset (onsets from /faults);
  * falls: the trunk going from up to below spec.FALL_HEIGHT or tilted beyond spec.FALL_TILT (ground truth odom);
  * the estimator's diagnosis of each fault: the most frequent /joint_status impaired_joint while it is in force,
    and the time to the first correct diagnosis;
  * the distance travelled (path length in the ground plane);
  * what the recorder missed (metadata.yaml custom_data `dropped`: messages per topic the bag lacks);
and plots commanded vs measured forward velocity with the onsets marked, and the estimator's output below.

Times are seconds from the start of the bag, on the recorder's clock; fault onsets come from the FaultState
onset field (the fault manager's clock: both are sim time, or both wall time, in one trial).
The bundle whose ranges clamp the command is --policy, or else the one the bag's policy_node /diagnostics name.
Messages are decoded with rclpy's own CDR codec (rosbags' codec once rejected rclpy-serialized JointState).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError

from impaired_loco import robot_spec as spec
from impaired_loco.attitude import tilt
from impaired_loco.faults import FaultMode
from impaired_loco.policy_bundle import BundleError, read_command_ranges
from impaired_loco_recording.bag_reindex import is_indexed
from impaired_loco_recording.recorder import describe_os_error, read_dropped

NORMAL_LABEL = "normal"  # the estimator's "all joints normal" (status 0, impaired_joint "")
# s after a change of the commanded vx before tracking counts: the policy node's slew limit (1 m/s^2) takes 1.5 s to
# the bundle's largest forward command (1.5 m/s), and the gait follows its ramp within about 0.5 s (a demo's
# 0 -> 1 m/s: error 0.05 m/s from 1.0 s on). Counting the ramp made the acceleration from standstill the "before
# the fault" error (0.270 m/s before, 0.241 after in a demo; 0.046 before from 2 s on).
SETTLE_S = 2.0


@dataclass(frozen=True)
class FaultEvent:
    joint: str  # short name, e.g. "FL_calf"
    mode: str  # "zero_torque" or "locked"
    onset: float  # s from bag start (negative: in force before recording began)
    end: float | None  # s when cleared or replaced; None = until the end of the bag


@dataclass
class TrialData:
    """The series a report needs, times in s from the bag start."""

    duration: float
    odom_t: np.ndarray  # (N,)
    position: np.ndarray  # (N, 3) m, odom frame
    quat_wxyz: np.ndarray  # (N, 4)
    vx: np.ndarray  # (N,) m/s, forward velocity in the trunk frame
    cmd_t: np.ndarray  # (M,)
    cmd_vx: np.ndarray  # (M,) m/s
    faults: list[FaultEvent] = field(default_factory=list)
    status_t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,)
    status: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (K,) 0 = normal, k = joint k-1
    dropped: dict[str, int] = field(default_factory=dict)  # topic -> messages the recorder missed
    # [min, max] m/s of vx the policy node clamps /cmd_vel to (its bundle's range); None: unknown, the raw command.
    cmd_range_vx: tuple[float, float] | None = None
    ranges_from: str = ""  # which bundle gave cmd_range_vx, or why there is none


def commanded_vx(data: TrialData) -> np.ndarray:
    """Each /cmd_vel's vx as the policy node takes it: clamped to cmd_range_vx (raw where it is unknown)."""
    return data.cmd_vx if data.cmd_range_vx is None else np.clip(data.cmd_vx, *data.cmd_range_vx)


def held_command(data: TrialData) -> tuple[np.ndarray, np.ndarray]:
    """(commanded vx at each odom sample, valid mask): the last command before it; invalid before the first."""
    idx = np.searchsorted(data.cmd_t, data.odom_t, side="right") - 1
    valid = idx >= 0
    return np.where(valid, commanded_vx(data)[np.maximum(idx, 0)] if data.cmd_vx.size else 0.0, np.nan), valid


def steady(data: TrialData) -> np.ndarray:
    """Mask of the odom samples at least SETTLE_S after the last change of the commanded vx (the first command
    is one): the tracking of a command, not the ramp to it."""
    changes = data.cmd_t[np.diff(commanded_vx(data), prepend=np.nan) != 0.0]
    if not changes.size:
        return np.zeros(data.odom_t.shape, dtype=bool)
    idx = np.searchsorted(changes, data.odom_t, side="right") - 1
    return (idx >= 0) & (data.odom_t - changes[np.maximum(idx, 0)] >= SETTLE_S)


def _rmse(err: np.ndarray, mask: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(err[mask] ** 2))) if mask.any() else None


def _label(status: int) -> str:
    return NORMAL_LABEL if status == 0 else spec.JOINT_SHORT_NAMES[status - 1]


def summarize(data: TrialData) -> dict:
    """The report as a dict (JSON-ready): tracking, falls, diagnoses, distance."""
    cmd, valid = held_command(data)
    valid &= steady(data)
    err = data.vx - cmd
    t = data.odom_t
    onsets = sorted(f.onset for f in data.faults)
    faults = []
    for fault in sorted(data.faults, key=lambda f: f.onset):
        start = max([o for o in onsets if o < fault.onset], default=-np.inf)
        later = [o for o in onsets if o > fault.onset]
        stop = min([fault.end if fault.end is not None else np.inf] + later)
        before = valid & (t >= start) & (t < fault.onset)
        after = valid & (t >= fault.onset) & (t < stop)
        entry = {
            "joint": fault.joint, "mode": fault.mode, "onset_s": round(fault.onset, 3),
            "end_s": None if fault.end is None else round(fault.end, 3),
            "rmse_vx_before": _rmse(err, before), "rmse_vx_after": _rmse(err, after),
        }
        in_force = (data.status_t >= fault.onset) & (data.status_t < stop)
        labels = [_label(int(s)) for s in data.status[in_force]]
        if labels:
            diagnosis, count = collections.Counter(labels).most_common(1)[0]
            hits = data.status_t[in_force][np.array(labels) == fault.joint]
            entry.update(
                diagnosis=diagnosis, diagnosis_fraction=round(count / len(labels), 3),
                diagnosis_correct=diagnosis == fault.joint,
                detection_latency_s=round(float(hits[0] - max(fault.onset, 0.0)), 3) if hits.size else None,
            )
        else:
            entry.update(diagnosis=None, diagnosis_fraction=None, diagnosis_correct=None, detection_latency_s=None)
        faults.append(entry)

    fallen = (data.position[:, 2] < spec.FALL_HEIGHT) | (tilt(data.quat_wxyz) > spec.FALL_TILT)
    # A fall is going from up to down; lying at the start (before the stand-up) is not one.
    falls = np.flatnonzero(~fallen[:-1] & fallen[1:]) + 1
    up = np.flatnonzero(~fallen)
    step = np.linalg.norm(np.diff(data.position[:, :2], axis=0), axis=1)
    return {
        "duration_s": round(data.duration, 3),
        "odom_samples": int(t.size),
        "rmse_vx": _rmse(err, valid),
        "command_range_vx": None if data.cmd_range_vx is None else [float(v) for v in data.cmd_range_vx],
        "command_ranges_from": data.ranges_from,
        "first_command_s": round(float(data.cmd_t[0]), 3) if data.cmd_t.size else None,
        "faults": faults,
        "falls": int(falls.size),
        "first_fall_s": round(float(t[falls[0]]), 3) if falls.size else None,
        "started_down": bool(fallen[0]) if t.size else False,  # lying (or fallen) at the first sample
        "first_up_s": round(float(t[up[0]]), 3) if up.size else None,  # first sample with the trunk up
        "distance_m": round(float(step.sum()), 3),
        "displacement_m": round(float(np.linalg.norm(data.position[-1, :2] - data.position[0, :2])), 3)
        if t.size else 0.0,
        "recorder_dropped": dict(data.dropped),
    }


def plot(data: TrialData, summary: dict, path: Path) -> Path:
    """PNG: commanded vs measured forward velocity with the onsets, and the estimator's output below."""
    import matplotlib

    matplotlib.use("Agg")  # files only, no display; chosen before pyplot is imported
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(10, 6), height_ratios=(3, 2))
    top.plot(data.odom_t, data.vx, lw=0.8, label="measured vx (odom)")
    if data.cmd_t.size:
        end = max(data.duration, float(data.cmd_t[-1]))
        commanded = commanded_vx(data)
        clamp = "" if data.cmd_range_vx is None else f", clamped to {list(data.cmd_range_vx)}"
        top.step(np.append(data.cmd_t, end), np.append(commanded, commanded[-1]), where="post",
                 lw=1.5, label=f"commanded vx (/cmd_vel{clamp})")
    for fault in data.faults:
        for ax in (top, bottom):
            ax.axvline(fault.onset, color="red", ls="--", lw=1)
        top.annotate(f"{fault.joint} {fault.mode}", (fault.onset, 1.0), xycoords=("data", "axes fraction"),
                     xytext=(3, -12), textcoords="offset points", color="red", fontsize=8)
    top.set_ylabel("forward velocity (m/s)")
    title = f"steady-state RMSE {summary['rmse_vx']:.3f} m/s" if summary["rmse_vx"] is not None else "no RMSE"
    top.set_title(f"{path.stem}: {title}, falls {summary['falls']}, distance {summary['distance_m']:.2f} m")
    top.legend(loc="lower right", fontsize=8)
    if data.status_t.size:
        bottom.step(data.status_t, data.status, where="post", lw=1, label="estimated impaired joint")
        for fault in data.faults:
            truth = spec.resolve_joint(fault.joint).index + 1
            bottom.hlines(truth, fault.onset, fault.end if fault.end is not None else data.duration,
                          color="red", lw=3, alpha=0.4, label=f"true: {fault.joint}")
        bottom.legend(loc="upper left", fontsize=8)
    else:
        bottom.text(0.5, 0.5, "no /joint_status in this bag", ha="center", va="center", transform=bottom.transAxes)
    bottom.set_yticks(range(spec.NUM_JOINTS + 1), [NORMAL_LABEL, *spec.JOINT_SHORT_NAMES], fontsize=7)
    bottom.set_ylim(-0.5, spec.NUM_JOINTS + 0.5)
    bottom.set_xlabel("time since start of bag (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def read_bag(bag: Path, policy: str | None = None) -> TrialData:
    """Load the series from a trial bag (needs the sourced workspace for the message types). `policy`: the bundle
    (name or path) the policy node ran, whose vx range clamps the command; None: the one the bag's policy_node
    /diagnostics name.

    Raises:
        ValueError: when the bag has no /odom messages (nothing to report on).
    """
    # The ROS message types are needed here only: summarize() and plot() work without a sourced workspace.
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from impaired_loco_interfaces.msg import FaultState, JointStatusEstimate
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    types = {"/odom": Odometry, "/cmd_vel": Twist, "/faults": FaultState, "/joint_status": JointStatusEstimate,
             "/diagnostics": DiagnosticArray}
    series: dict[str, list] = {topic: [] for topic in types}
    with Reader(bag) as reader:
        t0 = reader.start_time
        duration = reader.duration * 1e-9
        wanted = [c for c in reader.connections if c.topic in types]
        for connection, stamp, raw in reader.messages(connections=wanted):
            series[connection.topic].append(((stamp - t0) * 1e-9, deserialize_message(raw, types[connection.topic])))
    if not series["/odom"]:
        raise ValueError(f"{bag}: no /odom messages; record a simulated trial (the sim bridge publishes /odom)")

    odom = series["/odom"]
    pose = [m.pose.pose for _, m in odom]
    cmd_range_vx, ranges_from = vx_range(policy or policy_in(series["/diagnostics"]))
    return TrialData(
        duration=duration,
        odom_t=np.array([t for t, _ in odom]),
        position=np.array([[p.position.x, p.position.y, p.position.z] for p in pose]),
        quat_wxyz=np.array([[p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z] for p in pose]),
        vx=np.array([m.twist.twist.linear.x for _, m in odom]),
        cmd_t=np.array([t for t, _ in series["/cmd_vel"]]),
        cmd_vx=np.array([m.linear.x for _, m in series["/cmd_vel"]]),
        faults=_fault_events(series["/faults"], t0),
        status_t=np.array([t for t, _ in series["/joint_status"]]),
        status=np.array([int(m.status) for _, m in series["/joint_status"]], dtype=int),
        dropped=read_dropped(bag),
        cmd_range_vx=cmd_range_vx,
        ranges_from=ranges_from,
    )


def policy_in(diagnostics: list) -> str | None:
    """The bundle the policy node's /diagnostics name (its status's hardware_id), or None."""
    for _, array in diagnostics:
        for status in array.status:
            if status.name.startswith("policy_node") and status.hardware_id:
                return status.hardware_id
    return None


def vx_range(policy: str | None) -> tuple[tuple[float, float] | None, str]:
    """([min, max] vx of the bundle `policy`, which bundle) or (None, why not)."""
    if policy is None:
        return None, "no bundle known (no policy_node /diagnostics in the bag; give --policy)"
    try:
        # The checks of the load the node made, not a reader of its own: the node took its ranges the same way.
        ranges, name = read_command_ranges(policy)
    except BundleError as exc:
        return None, f"bundle {policy} not readable, give --policy: {exc}"
    low, high = ranges[0]
    return (float(low), float(high)), f"bundle {name}"


def _fault_events(messages: list, t0_ns: int) -> list[FaultEvent]:
    """Faults from a sequence of FaultState messages: one event per (joint, onset), ended when it changes."""
    names = {int(m): m.name.lower() for m in FaultMode}
    events: dict[tuple[int, int], dict] = {}
    current: dict[int, tuple[int, int]] = {}  # joint -> key of the fault in force
    for t, msg in messages:
        for j in range(spec.NUM_JOINTS):
            mode = int(msg.mode[j])
            onset_ns = msg.onset[j].sec * 1_000_000_000 + msg.onset[j].nanosec
            key = (j, onset_ns) if mode != FaultMode.NORMAL else None
            if current.get(j) not in (None, key):  # the old fault was cleared or replaced
                events[current[j]]["end"] = t
            if key is not None and key not in events:
                events[key] = {"joint": spec.JOINT_SHORT_NAMES[j], "mode": names[mode],
                               "onset": (onset_ns - t0_ns) * 1e-9, "end": None}
            if key is None:
                current.pop(j, None)
            else:
                current[j] = key
    return [FaultEvent(**e) for e in events.values()]


def report(bag: Path, plot_path: Path | None = None, policy: str | None = None) -> dict:
    """Read `bag`, summarize it and write the plot (default: <bag>_report.png beside the bag directory); `policy`
    as in read_bag."""
    bag = Path(bag)
    data = read_bag(bag, policy)
    summary = summarize(data)
    plot_path = plot_path or bag.parent / f"{bag.name}_report.png"
    summary["bag"] = str(bag)
    summary["plot"] = str(plot(data, summary, plot_path))
    return summary


def format_summary(summary: dict) -> str:
    """The summary as lines for a terminal."""
    def num(v, unit=""):
        return "n/a" if v is None else f"{v:.3f}{unit}"

    lines = [
        f"bag {summary['bag']}: {summary['duration_s']:.1f} s, {summary['odom_samples']} odom samples",
        f"  forward velocity RMSE {num(summary['rmse_vx'], ' m/s')}, falls {summary['falls']}"
        + (f" (first at {summary['first_fall_s']:.2f} s)" if summary["falls"] else ""),
        f"  RMSE in steady state (from {SETTLE_S:g} s after each change of the command) against {reference(summary)}",
        f"  distance {summary['distance_m']:.2f} m (displacement {summary['displacement_m']:.2f} m)",
    ]
    for f in summary["faults"]:
        lines.append(
            f"  fault {f['joint']} {f['mode']} at {f['onset_s']:.2f} s: RMSE before {num(f['rmse_vx_before'])}, "
            f"after {num(f['rmse_vx_after'])} m/s; estimator says {f['diagnosis'] or 'nothing (no /joint_status)'}"
            + (f" ({100 * f['diagnosis_fraction']:.0f} % of the time, first correct after "
               f"{num(f['detection_latency_s'], ' s')})" if f["diagnosis"] else "")
        )
    if not summary["faults"]:
        lines.append("  no faults in this bag")
    if dropped := summary.get("recorder_dropped"):
        lines.append(f"  the recorder missed {sum(dropped.values())} messages, not in the bag: "
                     + ", ".join(f"{t} {n}" for t, n in dropped.items()))
    lines.append(f"  plot: {summary['plot']}")
    return "\n".join(lines)


def reference(summary: dict) -> str:
    """What the RMSE measures against, in words."""
    if summary["command_range_vx"] is None:
        return f"the raw /cmd_vel vx: {summary['command_ranges_from']}"
    low, high = summary["command_range_vx"]
    return f"/cmd_vel vx clamped to [{low:g}, {high:g}] m/s as the policy node does ({summary['command_ranges_from']})"


def _hint_reindex(bag: Path) -> None:
    if bag.is_dir() and any(bag.glob("*.mcap")) and not is_indexed(bag):
        print(f"trial_report: {bag} has no index: its recorder did not close it (killed?). Rebuild it with\n"
              f"  trial_reindex {bag}\n(or python -m impaired_loco_recording.bag_reindex {bag}), "
              "then run trial_report again", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="trial_report", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="bag directory written by trial_recorder")
    parser.add_argument("--plot", type=Path, help="PNG to write (default: <bag>_report.png beside the bag)")
    parser.add_argument("--json", type=Path, help="also write the summary as JSON here")
    parser.add_argument("--policy", help="bundle (name under policies/ or path) the policy node ran: its vx range "
                        "clamps the command (default: the bundle the bag's policy_node /diagnostics name)")
    args = parser.parse_args(argv)
    try:
        summary = report(args.bag, args.plot, args.policy)
    except OSError as err:
        if err.filename and Path(err.filename).suffix == ".png":  # the bag was read; its plot cannot be written
            print(f"trial_report: cannot write the plot {err.filename}: {describe_os_error(err)}; give --plot PATH "
                  "on a writable disk", file=sys.stderr)
            return 1
        reason = f"cannot read {err.filename or args.bag}: {describe_os_error(err)}" if err.errno else str(err)
        print(f"trial_report: {reason}", file=sys.stderr)
        _hint_reindex(args.bag)
        return 1
    except (ReaderError, ValueError) as err:
        print(f"trial_report: {err}", file=sys.stderr)
        _hint_reindex(args.bag)
        return 1
    print(format_summary(summary))
    if args.json:
        try:
            args.json.write_text(json.dumps(summary, indent=2))
        except OSError as err:
            print(f"trial_report: cannot write {args.json}: {describe_os_error(err)}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
