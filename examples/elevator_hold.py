"""A 50 Hz position controller holding an elevator at a set point: the mechanism
exported as an FMU and stepped in Co-Simulation, as robot code would drive it.

    python examples/elevator_hold.py [--setpoint 0.5] [--plot elevator_hold.png]

The two-Kraken elevator of models/elevator_kraken.toml (80 A stator limit, 0.02 ohm
battery) lifts from rest to the set point and holds it against gravity.  The
controller sees only what the FMU outputs, sampled every 20 ms, and its duty cycle
is held in between (zero-order hold).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import everycalc

MODEL = Path(__file__).resolve().parents[1] / "models" / "elevator_kraken.toml"
RATE = 50.0  # Hz, a roboRIO's main loop


class PositionController:
    """PID on position with the speed as derivative; the integral (which finds the
    duty that holds the weight) runs only near the set point and while the output
    is not saturated, so the climb does not wind it up."""

    def __init__(self, setpoint: float, kp=8.0, ki=30.0, kd=0.5, zone=0.05, rate=RATE):
        self.setpoint, self.kp, self.ki, self.kd, self.zone, self.dt = setpoint, kp, ki, kd, zone, 1 / rate
        self.integral = 0.0

    def __call__(self, t: float, y: dict) -> float:
        error = self.setpoint - y["position"]
        duty = self.kp * error + self.ki * self.integral - self.kd * y["speed"]
        if abs(error) < self.zone and -1 < duty < 1:
            self.integral += error * self.dt
        return float(np.clip(duty, -1.0, 1.0))


def summary(traces: dict, setpoint: float) -> str:
    t, x = traces["time"], traces["position"]
    outside = np.flatnonzero(np.abs(x - setpoint) > 0.01)
    settled = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < len(t) else float("nan")
    return "\n".join([
        f"set point                     {setpoint:.3f} m",
        f"within 1 cm from              {settled:.2f} s",
        f"overshoot                     {max(x.max() - setpoint, 0) * 1000:.1f} mm",
        f"final position                {x[-1]:.6f} m (speed {traces['speed'][-1]:.1e} m/s)",
        f"holding duty                  {traces['duty_cycle'][-2]:.4f}",
        f"peak current per motor        {traces['motor_current'].max():.1f} A",
        f"lowest bus voltage            {traces['bus_voltage'].min():.2f} V",
    ])


def plot(traces: dict, setpoint: float, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traces["time"]
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    ax[0].plot(t, traces["position"], ".-", ms=3, label="position (FMU output, sampled at 50 Hz)")
    ax[0].axhline(setpoint, color="k", ls=":", label="set point")
    ax[0].set_ylabel("position [m]")
    ax[0].legend(loc="lower right")
    ax[1].step(t, traces["duty_cycle"], where="post", color="C2")
    ax[1].set_ylabel("duty cycle (held)")
    ax[2].plot(t, traces["motor_current"], label="per motor")
    ax[2].plot(t, traces["supply_current"], label="battery")
    ax[2].set_ylabel("current [A]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(loc="upper right")
    fig.suptitle("Kraken elevator held by a 50 Hz PID: the FMU in Co-Simulation")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setpoint", type=float, default=0.5, help="m (default 0.5)")
    ap.add_argument("--stop-time", type=float, default=3.0, help="s (default 3)")
    ap.add_argument("--plot", default="elevator_hold.png", help="PNG to write (default elevator_hold.png)")
    args = ap.parse_args(argv)
    mech = everycalc.load(MODEL)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = everycalc.export_fmu(mech, Path(tmp) / "elevator.fmu")
        traces = everycalc.cosimulate(fmu, PositionController(args.setpoint), rate=RATE, stop_time=args.stop_time)
    print(summary(traces, args.setpoint))
    plot(traces, args.setpoint, args.plot)
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
