"""``everycalc motors``: the motor library, with the source of every figure."""
from __future__ import annotations


def add_parser(sub):
    return sub.add_parser("motors", help="list the motor library", description="The motor library, with sources.")


def run(args) -> int:
    from ..motors import library

    lib = library()
    print(f"{'motor':<16}{'free speed':>12}{'stall torque':>14}{'stall current':>15}{'free current':>14}")
    for name, m in lib.items():
        print(f"{name:<16}{m['free_speed']:>12}{m['stall_torque']:>14}{m['stall_current']:>15}"
              f"{m['free_current']:>14}")
    print("\nsources:")
    for name, m in lib.items():
        print(f"  {name}: {m['source']}")
    return 0
