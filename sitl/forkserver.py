"""``python -m sitl.forkserver --fd N``: one process that has imported and compiled
everything a vehicle runs, forking each vehicle of a fleet from itself.

A vehicle process spends most of its start on imports (numpy, scipy, pymavlink's
dialect, numba) and on loading its compiled kernels: about 1.5 s of CPU for a
quadrotor and 0.7 s for a robot before its ready line, so 50 vehicles on two cores took
25–37 s to be ready. Forked from this process, which has paid that once, a vehicle is
ready in milliseconds, and the pages it never writes (the libraries' code and data,
numba's LLVM) stay shared among the whole fleet (copy-on-write).

Each child is an ordinary ``concord sitl`` process from then on: it runs
:func:`sitl.process.main` on its command line in its own process group, with the
stdout and stderr it was given, under its command line as its process title (what
``ps`` and ``pgrep -f`` show, as for a vehicle started as a program); it asks for
SIGTERM when its parent (this server) dies, and exits with that function's status. The
server exits when the launcher closes its
end of the socket (or dies), and its children then get their SIGTERM.

The launcher's side is :class:`gcs.launcher.ForkServer`. They speak over a UNIX
SOCK_SEQPACKET socket (fd ``N``, inherited), one JSON object per packet:

- server → launcher, once loaded: ``{"ready": true}``;
- launcher → server: ``{"spawn": ID, "argv": [...]}`` (and ``"program": "host"`` for a
  :mod:`sitl.host` of several vehicles) with the child's stdout and stderr as two file
  descriptors (SCM_RIGHTS);
- server → launcher: ``{"spawned": ID, "pid": PID}`` (or ``{"spawned": ID, "error": TEXT}``),
  then, when it ends, ``{"exited": PID, "status": S}`` (S negative: killed by signal −S,
  as :attr:`subprocess.Popen.returncode`).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import select
import signal
import socket
import sys

import setproctitle  # before any fork: it takes over the argv area that ps reads

from mission.wire.hosts import SPAWN_REQUEST_BYTES

REAP_EVERY_S = 0.05  #: how often ended children are looked for while the socket is quiet


def preload() -> None:
    """Import what a vehicle of either kind imports, and run a quadrotor's kernels once,
    so that numba's compiled code is loaded here and shared by every child."""
    import sitl.host  # noqa: F401  (a host's main)
    import sitl.process  # noqa: F401  (the vehicle's main)
    from mission.vocabulary import Kind
    from sitl.autopilot import Autopilot
    from sitl.consensus import install
    from sitl.face import Face
    from sitl.link import MemoryLink

    for kind in Kind:
        autopilot = Autopilot(kind)
        install(autopilot, 1)
        face = Face(autopilot, 1, [MemoryLink("GCS", lambda data: None)])
        for k in range(3):
            autopilot.tick(k * autopilot.dt_s)
            face.tick(k * autopilot.dt_s)
    gc.collect()
    gc.freeze()


#: what a spawn runs: a vehicle's command line (``concord sitl``), or a host's (:mod:`sitl.host`)
PROGRAMS = {"sitl": ("sitl.process", ["-m", "concord", "sitl"]), "host": ("sitl.host", ["-m", "sitl.host"])}


def _child(sock: socket.socket, program: str, argv: list[str], out_fd: int, err_fd: int) -> None:
    """In the forked child: become the vehicle process (or host) and never return."""
    code = 1
    try:
        sock.close()
        os.setpgid(0, 0)  # as the launcher's processes: a terminal's Ctrl-C goes to the launcher alone
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        for fd in (devnull, out_fd, err_fd):
            os.close(fd)
        module, title = PROGRAMS[program]
        setproctitle.setproctitle(" ".join([sys.executable, *title, *argv]))  # what ps and pgrep show
        code = importlib.import_module(module).main(argv)
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    except BaseException:  # noqa: BLE001 - the child must end here, whatever happened
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _send(sock: socket.socket, message: dict) -> None:
    try:
        sock.send(json.dumps(message).encode())
    except OSError:
        pass


def serve(sock: socket.socket) -> None:
    """Answer spawn requests until the launcher's end closes; report each child's end."""
    children: set[int] = set()
    _send(sock, {"ready": True})
    while True:
        ready, _, _ = select.select([sock], [], [], REAP_EVERY_S)
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            children.discard(pid)
            _send(sock, {"exited": pid, "status": os.waitstatus_to_exitcode(status)})  # −N: signal N
        if not ready:
            continue
        try:
            data, fds, _, _ = socket.recv_fds(sock, SPAWN_REQUEST_BYTES, 2)
        except OSError:
            return
        if not data:
            return  # the launcher is gone
        try:
            request = json.loads(data)
            ident, argv = request["spawn"], [str(a) for a in request["argv"]]
            program = str(request.get("program", "sitl"))
            if program not in PROGRAMS:
                raise ValueError(f"no program {program!r}")
            if len(fds) != 2:
                raise ValueError(f"a spawn needs its stdout and stderr, got {len(fds)} descriptors")
        except (ValueError, KeyError, TypeError) as error:
            for fd in fds:
                os.close(fd)
            _send(sock, {"spawned": None, "error": f"bad request: {error}"})
            continue
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            pid = os.fork()
        except OSError as error:
            _send(sock, {"spawned": ident, "error": str(error)})
        else:
            if pid == 0:
                _child(sock, program, argv, *fds)
            children.add(pid)
            _send(sock, {"spawned": ident, "pid": pid})
        for fd in fds:
            os.close(fd)


def main(argv: list[str] | None = None) -> int:
    """Load, then serve the launcher on the socket ``--fd`` until it closes; exit status 0."""
    parser = argparse.ArgumentParser(prog="python -m sitl.forkserver", description=__doc__.splitlines()[0])
    parser.add_argument("--fd", type=int, required=True, help="the inherited SOCK_SEQPACKET socket")
    args = parser.parse_args(argv)
    from mission.wire.vehicle_args import PARENT_PID_ENV, ask_for_death_signal

    ask_for_death_signal()  # the launcher gone (even kill -9): this server goes, and then its children
    os.environ[PARENT_PID_ENV] = str(os.getpid())  # each child asks for its own, from this server
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher stops us (and the fleet) itself
    sock = socket.socket(fileno=args.fd)
    preload()
    serve(sock)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
