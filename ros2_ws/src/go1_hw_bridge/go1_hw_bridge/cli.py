"""go1_hw: the hardware bridge's operator services from a shell, with rclpy alone (no ROS 2 command line needed).

    go1_hw estop                  # latch damping (any computer on the robot's ROS graph may)
    go1_hw stand-up               # damping -> stand, then hold
    go1_hw enable                 # follow the one /joint_commands publisher (the policy node)
    go1_hw handover               # follow the other publisher instead (while following one)
    go1_hw lie-down | damp
    go1_hw release                # release a latched e-stop: the local console, on the robot's computer only
    go1_hw status                 # the bridge's mode, e-stop and last event, from /diagnostics

Each request is one std_srvs/Trigger call of hw_bridge_node (its docstring and docs/INTERFACES.md). `release` is
never a network call: it goes through the console's Unix socket (go1_hw_bridge.console, as go1_estop_release),
which only a process of the bridge's user on the bridge's computer reaches; the network may latch an e-stop, it
cannot release one.

Run as `ros2 run go1_hw_bridge go1_hw ...` or, in the pip world, `python -m go1_hw_bridge.cli ...`.

Exit codes: 0 the bridge accepted, 1 it refused (its reason on stderr), 2 no bridge answered in time (or a usage
error).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from go1_hw_bridge import console

ACCEPTED, REFUSED, UNREACHED = 0, 1, 2
# s after a brand-new client has found the service before it sends a request that must not be repeated: a server
# can answer before its response writer has matched the new client's reader, and that answer is lost (Fast DDS).
MATCH_SETTLE = 0.5
RESEND_PERIOD = 0.5  # s between sends of a repeatable request (estop, damp) that has no answer yet


@dataclass(frozen=True)
class Action:
    service: str  # relative to the bridge's node ("~/...") or absolute
    repeatable: bool  # sending it twice does what once does: sent at once and again until answered
    help: str


ACTIONS: dict[str, Action] = {
    "estop": Action("/estop", True, "latch damping until released (go1_hw release, or the remote's chord)"),
    "damp": Action("~/damp", True, "damping now (not latched: stand-up leaves it)"),
    "stand-up": Action("~/stand_up", False, "ramp from the measured pose to the stand (2 s), then hold it"),
    "lie-down": Action("~/lie_down", False, "ramp to the lying pose (2 s), then damping"),
    "enable": Action("~/enable_commands", False,
                     "follow /joint_commands from its one publisher (refused unless its command is fresh and "
                     "near the measured pose)"),
    "handover": Action("~/handover", False, "while following one publisher, follow the other one instead"),
}
RELEASE, STATUS = "release", "status"


def service_name(action: Action, node: str) -> str:
    return f"{node.rstrip('/')}/{action.service[2:]}" if action.service.startswith("~/") else action.service


def _ros_context(domain: int):
    """An rclpy context and node on `domain`, over the stack's UDP-only discovery (a LOCALHOST shell's shared
    memory stalls a walking robot's bridge ~0.33 s when a participant joins: impaired_loco_ros.discovery)."""
    import rclpy
    from impaired_loco_ros.discovery import udp_instead_of_localhost

    os.environ.update(udp_instead_of_localhost(os.environ))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(f"go1_hw_cli_{os.getpid()}", context=context)
    return rclpy, context, node


def _spin_until(executor, done: threading.Event, deadline: float) -> bool:
    while not done.is_set() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done.is_set()


def call(action: Action, node_name: str, domain: int, timeout: float) -> tuple[int, str]:
    """Call `action`'s service of the bridge `node_name`; (exit code, the bridge's message or why it failed)."""
    rclpy, context, node = _ros_context(domain)
    from impaired_loco_ros.qos import SERVICE_QOS
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    name = service_name(action, node_name)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        client = node.create_client(Trigger, name, qos_profile=SERVICE_QOS)
        while not client.service_is_ready():
            if time.monotonic() >= deadline:
                return UNREACHED, (f"no {name} within {timeout:g} s: is hw_bridge_node running (ROS_DOMAIN_ID "
                                   f"{domain}, node {node_name})?")
            executor.spin_once(timeout_sec=0.05)
        if not action.repeatable:
            _spin_until(executor, threading.Event(), min(deadline, time.monotonic() + MATCH_SETTLE))
        done = threading.Event()
        futures = []
        while True:
            future = client.call_async(Trigger.Request())
            future.add_done_callback(lambda _f: done.set())
            futures.append(future)
            wait = RESEND_PERIOD if action.repeatable else timeout
            if _spin_until(executor, done, min(deadline, time.monotonic() + wait)):
                break
            if time.monotonic() >= deadline:
                return UNREACHED, (f"{name} did not answer within {timeout:g} s" + (
                    "" if action.repeatable else "; go1_hw status shows whether it was done"))
        response = next(f.result() for f in futures if f.done())
        return (ACCEPTED if response.success else REFUSED), response.message
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def status(domain: int, timeout: float) -> tuple[int, str]:
    """The next hw_bridge status on /diagnostics (1 Hz): (exit code, one line)."""
    rclpy, context, node = _ros_context(domain)
    from diagnostic_msgs.msg import DiagnosticArray
    from impaired_loco_ros.qos import RELIABLE_QOS
    from rclpy.executors import SingleThreadedExecutor

    found: list[str] = []
    done = threading.Event()

    def take(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "hw_bridge" and not done.is_set():
                values = {kv.key: kv.value for kv in st.values}
                found.append(f"{st.message} (estop {values.get('estop')}, following {values.get('command_source')}; "
                             f"release: {values.get('estop_release')})")
                done.set()

    node.create_subscription(DiagnosticArray, "/diagnostics", take, RELIABLE_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        if _spin_until(executor, done, time.monotonic() + timeout):
            return ACCEPTED, found[0]
        return UNREACHED, f"no hw_bridge status on /diagnostics within {timeout:g} s (ROS_DOMAIN_ID {domain})"
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def release(socket_path: Path, timeout: float) -> tuple[int, str]:
    try:
        ok, message = console.request(socket_path, console.RELEASE, timeout)
    except OSError as exc:
        return UNREACHED, (f"no bridge console at {socket_path} ({exc.strerror or exc}): run this on the robot's "
                           "computer as the bridge's user, with the bridge's --domain/--node or --socket; the "
                           "bridge's inputs.estop_reset_authority must name console")
    return (ACCEPTED if ok else REFUSED), message


def parser() -> argparse.ArgumentParser:
    out = argparse.ArgumentParser(
        prog="go1_hw",
        description="Operate the hardware bridge (hw_bridge_node) from a shell. Order on a new robot "
                    "(docs/real_go1.md): estop and release first, then stand-up hanging, enable, and only then the "
                    "ground. Exit 0 accepted, 1 refused (the bridge's reason), 2 no bridge answered.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="release is local only: it talks to the bridge's console socket on this computer, never over the "
               "network (the network may latch an e-stop, only the operator's own device releases it).",
    )
    console.add_bridge_arguments(out)
    out.add_argument("--timeout", type=float, default=10.0,
                     help="s to wait for the bridge (10; discovery alone takes a few s)")
    verbs = out.add_subparsers(dest="verb", required=True, metavar="COMMAND")
    for verb, action in ACTIONS.items():
        verbs.add_parser(verb, help=f"{action.help} [{action.service}]", description=action.help)
    rel = verbs.add_parser(RELEASE, help="release a latched e-stop through the local console (robot's computer)",
                           description="Release the latched e-stop through the bridge's console socket on this "
                                       "computer (as go1_estop_release). The robot stays in damping: stand-up next.")
    rel.add_argument("--socket", type=Path, default=None,
                     help="the bridge's inputs.console_socket (default: its default for --domain/--node)")
    verbs.add_parser(STATUS, help="the bridge's mode, e-stop and last event (/diagnostics)")
    return out


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not args.timeout > 0.0:
        print("go1_hw: --timeout must be > 0 s", file=sys.stderr)
        return UNREACHED
    if args.verb == RELEASE:
        code, message = release(args.socket or console.default_socket_path(args.domain, args.node), args.timeout)
    elif args.verb == STATUS:
        code, message = status(args.domain, args.timeout)
    else:
        code, message = call(ACTIONS[args.verb], args.node, args.domain, args.timeout)
    if code == UNREACHED:
        print(f"go1_hw {args.verb}: {message}", file=sys.stderr)
    else:
        print(f"{'ok' if code == ACCEPTED else 'refused'}: {args.verb}: {message}",
              file=sys.stdout if code == ACCEPTED else sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
