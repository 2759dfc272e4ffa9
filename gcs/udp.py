"""The ground station's UDP socket: bound where the link listens, non-blocking, with a
large receive queue, and the count of datagrams the kernel dropped when it was full.

:class:`gcs.link.GcsLink` parses and routes; this is only the socket under it, the one
piece of the link that talks to the operating system.
"""

from __future__ import annotations

import socket
import struct

from mission.ports import LinkError

MAX_DATAGRAM = 65535
RECEIVE_BUFFER_BYTES = 4 << 20  #: asked for; the kernel caps it at net.core.rmem_max
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux's value; not exported by Python
_ANC_SIZE = socket.CMSG_SPACE(4)


class DatagramSocket:
    """A bound, non-blocking UDP socket for ``listen`` (``udpin`` binds ``host:port``;
    ``udpout`` binds an ephemeral port and remembers ``host:port`` in :attr:`targets`).

    Raises :class:`mission.ports.LinkError` when the host does not resolve or the bind fails.
    """

    def __init__(self, listen: str, mode: str, host: str, port: int) -> None:
        try:
            target = (socket.gethostbyname(host), port)
        except OSError as error:
            raise LinkError(f"{listen}: cannot resolve {host!r}: {error}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if mode == "udpin":
                self.sock.bind(target)
            else:
                self.sock.bind(("127.0.0.1" if target[0].startswith("127.") else "0.0.0.0", 0))
        except OSError as error:
            self.sock.close()
            raise LinkError(f"{listen}: {error.strerror or error}") from None
        self.sock.setblocking(False)
        for option, value in ((socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES), (socket.SO_SNDBUF, 1 << 20)):
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, option, value)
            except OSError:
                pass
        #: the receive queue the kernel granted, bytes (Linux: capped by net.core.rmem_max; it
        #: holds about this / 1000 datagrams of telemetry, i.e. how long a poll may be late)
        self.receive_buffer_bytes = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
            self.ancillary = True
        except OSError:
            self.ancillary = False
        self.targets: list[tuple[str, int]] = [target] if mode == "udpout" else []  #: where udpout sends first
        self.kernel_dropped = 0  #: datagrams the kernel dropped on a full queue, since the socket opened

    @property
    def address(self) -> tuple[str, int]:
        """Where it is bound (host, port)."""
        return self.sock.getsockname()

    def fileno(self) -> int:
        """The file descriptor (for ``select``, or an event loop's ``add_reader``)."""
        return self.sock.fileno()

    def receive(self) -> tuple[bytes, tuple[str, int]] | None:
        """The next datagram and its sender, or None when none is waiting. An OSError
        (ECONNREFUSED from an earlier send, and the like) is the caller's to count."""
        try:
            if not self.ancillary:
                return self.sock.recvfrom(MAX_DATAGRAM)
            data, anc, _flags, address = self.sock.recvmsg(MAX_DATAGRAM, _ANC_SIZE)
        except (BlockingIOError, InterruptedError):
            return None
        for level, kind, value in anc:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                self.kernel_dropped = struct.unpack("I", value[:4])[0]
        return data, address

    def send(self, frame: bytes, address: tuple[str, int]) -> None:
        """Send one datagram (OSError when it would block, or cannot go: the caller's to count)."""
        self.sock.sendto(frame, address)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
