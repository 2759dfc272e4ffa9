"""Read and set parameters with pymavlink, as against a PX4 SITL.

    .venv/bin/concord sitl quad
    .venv/bin/python examples/parameters.py MPC_XY_CRUISE 1.5

It listens where the vehicle sends (PX4's API port, 14540), asks for the whole list
(PARAM_REQUEST_LIST), prints how many there are, reads the one named, sets it
(PARAM_SET) and prints the value the vehicle answers with. Exit 0, or 1 if the vehicle
does not answer or refuses the name.
"""

from __future__ import annotations

import argparse
import time

from pymavlink import mavutil


def read_all(link, timeout_s: float = 10.0) -> dict[str, float]:
    """Every parameter, by name, from PARAM_VALUE answers to one PARAM_REQUEST_LIST."""
    link.mav.param_request_list_send(link.target_system, link.target_component)
    values: dict[str, float] = {}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is None:
            continue
        values[msg.param_id] = msg.param_value
        if len(values) == msg.param_count:
            break
    return values


def set_param(link, name: str, value: float, timeout_s: float = 5.0) -> float | None:
    """Set ``name`` (a float parameter) to ``value``; the value the vehicle answers with."""
    link.mav.param_set_send(link.target_system, link.target_component, name.encode(), value,
                            mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", help="a parameter's name, e.g. MPC_XY_CRUISE")
    parser.add_argument("value", type=float, help="the value to set")
    parser.add_argument("--url", default="udpin:127.0.0.1:14540", help="pymavlink connection (default: PX4's API port)")
    args = parser.parse_args()
    link = mavutil.mavlink_connection(args.url, source_system=254)
    heartbeat = link.wait_heartbeat(timeout=20)
    if heartbeat is None:
        print(f"no vehicle heard on {args.url}")
        return 1
    link.target_system, link.target_component = heartbeat.get_srcSystem(), heartbeat.get_srcComponent()
    values = read_all(link)
    print(f"system {link.target_system}: {len(values)} parameters")
    if args.name not in values:
        print(f"{args.name}: no such parameter")
        return 1
    print(f"{args.name} = {values[args.name]:g}")
    answer = set_param(link, args.name, args.value)
    if answer is None:
        print(f"{args.name}: no answer to the PARAM_SET")
        return 1
    print(f"{args.name} set to {answer:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
