"""The robot's local console: release a latched e-stop from the robot's own computer, out of the network's reach.

Any node on the ROS graph can call a service, so /estop_reset from the network cannot be the operator (issue 25:
a rogue node released an e-stop the operator had latched). hw_bridge_node with `inputs.estop_reset_authority`
naming `console` listens on a Unix socket instead: a file on the robot's computer that DDS peers cannot reach,
answering only processes of the bridge's own user or root (the kernel's peer credentials). This module is both
ends; no ROS:

    go1_estop_release                    # on the robot's computer, as the bridge's user
    python -m go1_hw_bridge.console      # the same without the installed script

One request per connection, one line each way: `estop_reset` -> `ok: <message>` or `refused: <message>`.
"""

from __future__ import annotations

import argparse
import os
import socket
import socketserver
import stat
import struct
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from go1_hw_bridge.errors import BridgeError

RELEASE = "estop_reset"
REQUEST_TIMEOUT = 2.0  # s a client may take to send its line: a stuck client cannot hold the console
POLL_INTERVAL = 0.5  # s: how soon close() stops the server thread
MAX_LINE = 256
_PEERCRED = struct.Struct("3i")  # pid, uid, gid (Linux struct ucred)


class ConsoleError(BridgeError):
    """The console socket cannot be opened (a private directory that is not, another bridge holds it)."""


def default_socket_path(domain_id: int, node: str = "/hw_bridge") -> Path:
    """Where a bridge of fully qualified name `node` on ROS domain `domain_id` listens by default: one socket per
    bridge, in a directory only this user can enter."""
    return Path("/tmp") / f"go1_hw_bridge-{os.getuid()}" / f"domain{domain_id}{node.replace('/', '_')}.sock"


def _private_directory(path: Path) -> None:
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = path.stat()
    if info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise ConsoleError(f"{path} must be a directory of this user's only (mode 700, owner uid {os.getuid()}): "
                           f"it is uid {info.st_uid}, mode {stat.S_IMODE(info.st_mode):o}")


def _clear_stale(path: Path) -> None:
    try:
        info = path.lstat()
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(info.st_mode):
        raise ConsoleError(f"{path} exists and is not a socket: remove it or set inputs.console_socket")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()  # a socket a dead bridge left behind
            return
    raise ConsoleError(f"another bridge serves the console at {path}: one per robot (or set inputs.console_socket)")


class ConsoleServer:
    """Serves the console on its own thread; `handle(request)` returns (accepted, message) for each request line
    of a peer of this user or root (`estop_reset` is the only request the CLI sends; the rest are refused by
    `handle`)."""

    def __init__(self, path: Path, handle: Callable[[str], tuple[bool, str]],
                 on_refusal: Callable[[str], None] = lambda message: None, private_dir: bool = False) -> None:
        """`private_dir`: create the socket's directory for this user only, and refuse one that is not (the
        default path lies in /tmp, where anyone could have made it first). Raises ConsoleError when the socket
        cannot be bound."""
        self.path = Path(path)
        if private_dir:
            _private_directory(self.path.parent)
        _clear_stale(self.path)

        class Handler(socketserver.StreamRequestHandler):
            timeout = REQUEST_TIMEOUT

            def handle(self) -> None:
                _pid, uid, _gid = _PEERCRED.unpack(
                    self.connection.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _PEERCRED.size))
                if uid not in (os.getuid(), 0):
                    on_refusal(f"console request from uid {uid} refused (only uid {os.getuid()} or root)")
                    self.wfile.write(b"refused: not this bridge's user\n")
                    return
                try:
                    line = self.rfile.readline(MAX_LINE).decode("utf-8", "replace").strip()
                except OSError:
                    return  # the client took too long
                if not line:
                    return  # closed without a request (another bridge looking whether this one is alive)
                ok, message = handle(line)
                try:
                    self.wfile.write(f"{'ok' if ok else 'refused'}: {message}\n".encode())
                except OSError:
                    pass  # the client went away before the answer; the request was handled

        try:
            self._server = socketserver.UnixStreamServer(str(self.path), Handler)
        except OSError as exc:
            raise ConsoleError(f"cannot listen on {self.path}: {exc.strerror or exc}") from None
        os.chmod(self.path, 0o600)
        self._thread = threading.Thread(target=self._server.serve_forever, args=(POLL_INTERVAL,),
                                        name="go1_console", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        if self._thread.is_alive():
            self._server.shutdown()
        self._server.server_close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def request(path: Path, line: str = RELEASE, timeout: float = 5.0) -> tuple[bool, str]:
    """Send one request to the console at `path`; (accepted, message).

    Raises:
        OSError: no bridge listens there (FileNotFoundError, ConnectionRefusedError) or it did not answer in time.
    """
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(str(path))
        sock.sendall(line.encode() + b"\n")
        answer = sock.makefile("rb").readline(MAX_LINE).decode("utf-8", "replace").strip()
    status, _, message = answer.partition(": ")
    if status not in ("ok", "refused"):
        return False, f"unexpected answer {answer!r}"
    return status == "ok", message


def add_bridge_arguments(parser: argparse.ArgumentParser) -> None:
    """--domain and --node, which name the bridge (and its console socket's default path) for go1_hw and
    go1_estop_release alike."""
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    parser.add_argument("--domain", type=int, default=int(domain) if domain.isdigit() else 0,
                        help="ROS_DOMAIN_ID of the bridge (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--node", default="/hw_bridge", help="the bridge's fully qualified node name (/hw_bridge)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="go1_estop_release",
        description="Release the hardware bridge's latched e-stop from the robot's own computer (the bridge's "
                    "inputs.estop_reset_authority must name console). The robot stays in damping: stand it up "
                    "again with ~/stand_up. Run it as the bridge's user (or root), on the computer the bridge runs on.",
    )
    parser.add_argument("--socket", type=Path, default=None,
                        help="the bridge's inputs.console_socket (default: the bridge's default for --domain/--node)")
    add_bridge_arguments(parser)
    parser.add_argument("--timeout", type=float, default=5.0, help="s to wait for the answer (5)")
    args = parser.parse_args(argv)
    path = args.socket or default_socket_path(args.domain, args.node)
    try:
        ok, message = request(path, RELEASE, args.timeout)
    except OSError as exc:
        print(f"go1_estop_release: no bridge console at {path} ({exc.strerror or exc}): is hw_bridge_node running "
              "on this computer with inputs.estop_reset_authority naming console, and --domain/--socket its own?",
              file=sys.stderr)
        return 2
    print(f"{'released' if ok else 'refused'}: {message}", file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
