"""Two "machines" on this one: the test's own network namespace and a new one, joined by
a veth pair on a private /24 with 1 ms of delay each way (``tc netem``, where the kernel
has it), for the tests of a fleet split across machines. Needs root (CAP_NET_ADMIN) and
``ip``; :func:`two_machines` skips the test cleanly where either is missing."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import pytest

SUBNET = "10.77.{}."  #: the pair's /24 (.1 here, .2 in the namespace), its third byte from the pid


@dataclass(frozen=True)
class Machines:
    """Where each end is: this namespace's address, the other's, how to run a command in
    the other (a prefix), and whether the link delays (netem)."""

    here: str
    there: str
    prefix: tuple[str, ...]
    delayed: bool


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@contextmanager
def two_machines() -> Iterator[Machines]:
    """The namespace and its link, removed on leaving (or the test skipped)."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command: network namespaces cannot be made here")
    tag = f"cc{os.getpid() % 100000}"
    ns, here_dev, there_dev = f"{tag}-ns", f"{tag}a", f"{tag}b"
    subnet = SUBNET.format(os.getpid() % 200 + 20)
    made = _ip("netns", "add", ns, check=False)
    if made.returncode != 0:
        pytest.skip(f"network namespaces are not permitted here: {made.stderr.strip()}")
    try:
        for args in (("link", "add", here_dev, "type", "veth", "peer", "name", there_dev),
                     ("link", "set", there_dev, "netns", ns),
                     ("addr", "add", f"{subnet}1/24", "dev", here_dev),
                     ("link", "set", here_dev, "up"),
                     ("netns", "exec", ns, "ip", "addr", "add", f"{subnet}2/24", "dev", there_dev),
                     ("netns", "exec", ns, "ip", "link", "set", there_dev, "up"),
                     ("netns", "exec", ns, "ip", "link", "set", "lo", "up")):
            _ip(*args)
        delayed = shutil.which("tc") is not None and all(
            subprocess.run([*prefix, "tc", "qdisc", "add", "dev", dev, "root", "netem", "delay", "1ms"],
                           capture_output=True).returncode == 0
            for prefix, dev in (((), here_dev), (("ip", "netns", "exec", ns), there_dev)))
        yield Machines(f"{subnet}1", f"{subnet}2", ("ip", "netns", "exec", ns), delayed)
    finally:
        _ip("link", "del", here_dev, check=False)
        _ip("netns", "del", ns, check=False)
