"""Two FMUs in one loop: a drivetrain drives to the scoring spot, then the elevator
lifts; they share nothing but the controller's logic.

    python examples/two_fmus.py [--plot two_fmus.png]

Both mechanisms are exported as FMUs (models/case_a_drivetrain.toml: two CIMs with
a traction limit; models/elevator_kraken.toml) and stepped side by side at 50 Hz.
While the robot drives, the elevator holds its carriage at the bottom; once the
robot is within 2 cm of the spot and nearly stopped, the elevator goes up.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import everycalc
from everycalc.fmu.cosim import CoSimFMU
from everycalc.fmu.idas_loop import sample_times

MODELS = Path(__file__).resolve().parents[1] / "models"
RATE = 50.0
SPOT, LIFT = 3.0, 0.8  # m: where the robot scores, how high the carriage goes

try:
    from elevator_hold import PositionController
except ImportError:  # run from elsewhere than examples/
    import sys
    sys.path.insert(0, str(Path(__file__).parent))
    from elevator_hold import PositionController


def run(stop_time: float, folder: Path) -> dict:
    drive_fmu = everycalc.export_fmu(everycalc.load(MODELS / "case_a_drivetrain.toml"), folder / "drive.fmu")
    lift_fmu = everycalc.export_fmu(everycalc.load(MODELS / "elevator_kraken.toml"), folder / "lift.fmu")
    drive_ctl = PositionController(SPOT, kp=2.0, ki=0.0, kd=0.6)
    lift_ctl = PositionController(0.0)
    rows, phase, lifted_at = [], "drive", None
    times = sample_times(RATE, stop_time)
    with CoSimFMU(drive_fmu) as drive, CoSimFMU(lift_fmu) as lift:
        for k, t in enumerate(times[:-1]):
            d, e = drive.outputs(), lift.outputs()
            if phase == "drive" and abs(d["position"] - SPOT) < 0.02 and abs(d["speed"]) < 0.05:
                phase, lifted_at, lift_ctl.setpoint = "lift", t, LIFT
            u_drive, u_lift = drive_ctl(t, d), lift_ctl(t, e)
            rows.append([t, d["position"], d["speed"], u_drive, e["position"], u_lift,
                         d["supply_current"] + e["supply_current"]])
            dt = times[k + 1] - t
            drive.step(u_drive, dt)
            lift.step(u_lift, dt)
    names = ["time", "drive_position", "drive_speed", "drive_duty", "lift_position", "lift_duty", "battery_current"]
    return dict(zip(names, np.array(rows).T)) | {"lifted_at": lifted_at}


def plot(traces: dict, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traces["time"]
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    ax[0].plot(t, traces["drive_position"], label="drivetrain travel")
    ax[0].plot(t, traces["lift_position"], label="elevator height")
    ax[0].axhline(SPOT, color="C0", ls=":")
    ax[0].axhline(LIFT, color="C1", ls=":")
    if traces["lifted_at"] is not None:
        ax[0].axvline(traces["lifted_at"], color="k", lw=0.8, ls="--", label="lift starts")
    ax[0].set_ylabel("position [m]")
    ax[0].legend(loc="center right")
    ax[1].step(t, traces["drive_duty"], where="post", label="drivetrain duty")
    ax[1].step(t, traces["lift_duty"], where="post", label="elevator duty")
    ax[1].set_ylabel("duty cycle (held)")
    ax[1].set_xlabel("time [s]")
    ax[1].legend(loc="upper right")
    fig.suptitle("Two FMUs, one 50 Hz loop: drive to the spot, then lift")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=6.0, help="s (default 6)")
    ap.add_argument("--plot", default="two_fmus.png", help="PNG to write (default two_fmus.png)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        traces = run(args.stop_time, Path(tmp))
    print(f"robot at the spot ({SPOT} m) from {traces['lifted_at']:.2f} s; "
          f"at {traces['time'][-1]:.2f} s: robot {traces['drive_position'][-1]:.4f} m, "
          f"carriage {traces['lift_position'][-1]:.4f} m; "
          f"peak battery current {traces['battery_current'].max():.0f} A")
    plot(traces, args.plot)
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
