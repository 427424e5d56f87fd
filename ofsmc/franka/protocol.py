"""The one request of Franka's robot protocol that libfranka's Python bindings do not expose:
the robot's model (``GetRobotModel``, robot server protocol version 10), the URDF the robot
itself serves.

The exchange is libfranka's own (``research_interface/robot/service_types.h`` of
libfranka-common): on the robot's TCP port 1337 a ``Connect`` (protocol version and a UDP port
for the state stream), then ``GetRobotModel``; every message is a little-endian header
``(command: u32, command_id: u32, size: u32)`` with ``size`` counting the header, and every
response starts with a one-byte status (0 = success). The connection is closed again before
libfranka connects for the control loop.
"""

from __future__ import annotations

import socket
import struct

from ofsmc.errors import RobotInterfaceError

__all__ = ["COMMAND_PORT", "PROTOCOL_VERSION", "fetch_robot_urdf"]

COMMAND_PORT = 1337
PROTOCOL_VERSION = 10
_CONNECT, _GET_ROBOT_MODEL = 0, 11
_HEADER = struct.Struct("<III")


def _receive(sock: socket.socket, size: int, host: str) -> bytes:
    chunks, got = [], 0
    while got < size:
        chunk = sock.recv(min(65536, size - got))
        if not chunk:
            raise RobotInterfaceError(f"the robot at {host} closed the connection in the middle "
                                      "of a response")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _request(sock: socket.socket, host: str, command: int, command_id: int,
             payload: bytes = b"") -> bytes:
    """Send one command and return its response's body (after the header)."""
    sock.sendall(_HEADER.pack(command, command_id, _HEADER.size + len(payload)) + payload)
    while True:
        got_command, got_id, size = _HEADER.unpack(_receive(sock, _HEADER.size, host))
        if size < _HEADER.size + 1:
            raise RobotInterfaceError(f"the robot at {host} sent a response of {size} bytes, "
                                      "shorter than its header and status")
        body = _receive(sock, size - _HEADER.size, host)
        if got_id == command_id and got_command == command:
            return body
        # a response to another command (none is pending here): skipped


def fetch_robot_urdf(host: str, *, timeout: float = 5.0, port: int = COMMAND_PORT) -> str:
    """The URDF of the robot at ``host`` (its ``GetRobotModel`` response).

    Args:
        host: the robot's (or a protocol-level simulator's) IP address or host name.
        timeout: [s] for the connection and each response.

    Raises:
        RobotInterfaceError: no connection, a refused ``Connect`` (another protocol version),
            or a robot that does not serve its model (firmware before protocol 10).
    """
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # Connect names a UDP port
    try:
        udp.bind(("", 0))
        udp_port = udp.getsockname()[1]
        try:
            sock = socket.create_connection((host, port), timeout=timeout)
        except OSError as err:
            raise RobotInterfaceError(f"cannot connect to a Franka robot at {host}:{port}: "
                                      f"{err} (is the robot on, FCI activated in Desk, or "
                                      "franky-sim running?)") from err
        with sock:
            sock.settimeout(timeout)
            try:
                body = _request(sock, host, _CONNECT, 1,
                                struct.pack("<HH", PROTOCOL_VERSION, udp_port))
                if body[0] != 0:
                    version = struct.unpack("<H", body[1:3])[0] if len(body) >= 3 else None
                    raise RobotInterfaceError(
                        f"the robot at {host} refused the connection (status {body[0]}: its "
                        f"protocol version {version} is not {PROTOCOL_VERSION}; ofsmc franka "
                        "needs libfranka ≥ 0.18, i.e. robot server version 10)")
                body = _request(sock, host, _GET_ROBOT_MODEL, 2)
            except (OSError, struct.error) as err:
                raise RobotInterfaceError(f"the robot at {host} did not answer the model "
                                          f"request: {err}") from err
    finally:
        udp.close()
    if body[0] != 0:
        raise RobotInterfaceError(f"the robot at {host} did not serve its model (status "
                                  f"{body[0]}); give the URDF with --urdf")
    text = body[1:].decode("utf-8", errors="replace")
    if "<robot" not in text:
        raise RobotInterfaceError(f"the robot at {host} served {len(text)} bytes that are not "
                                  "a URDF; give the URDF with --urdf")
    return text
