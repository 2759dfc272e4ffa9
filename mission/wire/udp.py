"""The UDP socket every Concord process opens, on either side of the wall: a vehicle's
links, the ground station's link, the world and the ground station's seat in it.

``udpin:HOST:PORT`` binds HOST:PORT; ``udpout:HOST:PORT`` binds an ephemeral port (on
loopback when HOST is a loopback address, else on the address the route to HOST leaves
from: :func:`source_address`) and remembers HOST:PORT
as its :attr:`~DatagramSocket.target`. The socket never blocks. On Linux the kernel's
count of datagrams dropped because the receive queue was full (a flood) is read from each
datagram's ``SO_RXQ_OVFL`` ancillary data into :attr:`~DatagramSocket.kernel_dropped`.
"""

from __future__ import annotations

import ipaddress
import socket
import struct

from mission.wire.ports import LinkError, parse_link_url

MAX_DATAGRAM = 65535
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux's value; not exported by Python
_ANC_SIZE = socket.CMSG_SPACE(4)


def source_address(target: tuple[str, int]) -> str:
    """The address of this machine that datagrams to ``target`` leave from: loopback for a
    loopback target, else the one the routing table picks (so that a vehicle's ready line
    can say where its datagrams come from, which is what the ground station admits).
    OSError when there is no route."""
    if ipaddress.ip_address(target[0]).is_loopback:
        return "127.0.0.1"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect(target)  # a UDP connect sends nothing: it only looks the route up
        return str(probe.getsockname()[0])


class DatagramSocket:
    """A bound, non-blocking UDP socket for ``url``.

    Parameters
    ----------
    url
        ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
    name
        What an error message calls it (default: the URL).
    receive_bytes, send_bytes
        The queues asked of the kernel (it caps them at net.core.rmem_max and wmem_max;
        None: its default).

    Raises :class:`mission.wire.ports.LinkError` for a URL of a bad form, a host that does not
    resolve, or a bind that fails.
    """

    def __init__(self, url: str, *, name: str | None = None, receive_bytes: int | None = 1 << 20,
                 send_bytes: int | None = None) -> None:
        self.url = url
        self.mode, host, port = parse_link_url(url)
        name = name or url
        try:
            address = (socket.gethostbyname(host), port)
        except OSError as error:
            raise LinkError(f"{name}: cannot resolve {host!r}: {error}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.mode == "udpout":
                self.sock.bind((source_address(address), 0))
            else:  # no SO_REUSEADDR: two processes must not share a port without noticing
                self.sock.bind(address)
        except OSError as error:
            self.sock.close()
            raise LinkError(f"{name}: {error.strerror or error}") from None
        self.sock.setblocking(False)
        for option, value in ((socket.SO_RCVBUF, receive_bytes), (socket.SO_SNDBUF, send_bytes)):
            if value is not None:
                try:
                    self.sock.setsockopt(socket.SOL_SOCKET, option, value)
                except OSError:
                    pass
        #: the receive queue the kernel granted, bytes (Linux: capped by net.core.rmem_max)
        self.receive_buffer_bytes = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
            self.ancillary = True
        except OSError:
            self.ancillary = False
        self.target: tuple[str, int] | None = address if self.mode == "udpout" else None  #: where udpout sends
        self.kernel_dropped = 0  #: datagrams the kernel dropped on a full queue, since the socket opened

    @property
    def address(self) -> tuple[str, int]:
        """Where it is bound (host, port): a port 0 in the URL shows here."""
        bound: tuple[str, int] = self.sock.getsockname()  # typeshed: Any, the family's shape (AF_INET here)
        return bound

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

    def send(self, data: bytes, address: tuple[str, int]) -> None:
        """Send one datagram (OSError when it would block, or cannot go: the caller's to count)."""
        self.sock.sendto(data, address)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
