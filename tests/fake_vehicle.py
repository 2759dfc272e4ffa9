"""A stand-in for ``concord sitl`` that starts in milliseconds, for the launcher's tests.

Run as ``python tests/fake_vehicle.py {quad,rover} [concord sitl options]``. It parses the
same options (bad ones: one line on stderr, exit 2), prints the ready line and sleeps
until SIGTERM/SIGINT (exit 0). ``$FAKE_VEHICLE`` changes that, as comma-separated items:

- ``fail=S``: system id S writes to stderr and exits 3 before it is ready;
- ``hang=S``: system id S never gets ready;
- ``die=S:T``: system id S exits 1 T seconds after it is ready;
- ``spam=B``: write B bytes to stdout and to stderr before the ready line;
- ``delay=T``: wait T seconds before the ready line;
- ``ignore_term``: ignore SIGTERM (only SIGKILL stops it).
"""

import argparse
import os
import signal
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # run as a script
from mission.wire.vehicle_args import ask_for_death_signal  # noqa: E402


def main() -> int:
    """Parse, print the ready line, sleep until told to stop."""
    ask_for_death_signal()  # as concord sitl does: no fake outlives its launcher
    parser = argparse.ArgumentParser(prog="concord sitl")
    parser.error = lambda message: (print(f"concord sitl: error: {message}", file=sys.stderr), sys.exit(2))
    parser.add_argument("kind", choices=("quad", "rover"))
    parser.add_argument("--instance", type=int, default=0)
    parser.add_argument("--sysid", type=int)
    parser.add_argument("--gcs-url", default="udpout:127.0.0.1:14550")
    parser.add_argument("--api-url")
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--home")
    parser.add_argument("--start")
    parser.add_argument("--controller", choices=("ismc", "lqr"))
    parser.add_argument("--state-dir")
    parser.add_argument("--signing-key")
    parser.add_argument("--param", action="append", default=[])
    parser.add_argument("--api-access")
    parser.add_argument("--world")  # accepted; the fake never joins it
    parser.add_argument("--world-key")
    args = parser.parse_args()
    sysid = args.sysid if args.sysid is not None else args.instance + 1
    api = args.api_url or f"udpout:127.0.0.1:{14540 + args.instance}"
    opts = dict(item.partition("=")[::2] for item in os.environ.get("FAKE_VEHICLE", "").split(",") if item)

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, signal.SIG_IGN if "ignore_term" in opts else (lambda *_: stop.append(1)))

    if opts.get("fail") == str(sysid):
        print(f"concord sitl: cannot open {api}: fake failure of system {sysid}", file=sys.stderr, flush=True)
        return 3
    if "spam" in opts:
        blob = "x" * 99 + "\n"
        for _ in range(int(opts["spam"]) // 100):
            sys.stdout.write(blob)
            sys.stderr.write(blob)
    if "delay" in opts:
        time.sleep(float(opts["delay"]))
    if opts.get("hang") != str(sysid):
        print(
            f"concord sitl {args.kind}: system {sysid}, GCS {args.gcs_url}, API {api}, {args.speedup:g}x, ready",
            flush=True,
        )
    die = opts.get("die", "")
    die_at = time.monotonic() + float(die.split(":")[1]) if die.split(":")[0] == str(sysid) else None
    while not stop:
        if die_at is not None and time.monotonic() >= die_at:
            print("fake vehicle: dying as asked", file=sys.stderr, flush=True)
            return 1
        time.sleep(0.02)
    return 0


if __name__ == "__main__":
    sys.exit(main())
