"""Cost per call of the digital twin's hardware models (actuator, sensors, radio link).

The simulator calls them for ~12 members at the 100 Hz module rate (sensors at
the physics rate), so each call must cost microseconds. The table compares the
compiled actuator law with the same model written as a per-member Python loop,
measured side by side in one run.

    python benchmarks/bench_sim_parts.py [--members 12] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import timeit

import numpy as np

from vtt.sim.actuator import SpiralZipperParams, extension_rate
from vtt.sim.link import LinkParams, RadioLinks
from vtt.sim.sensors import LoadCell, LoadCellParams, ToothCounter, ToothCounterParams


def looped_rate(p, pwm, force, length, lo, hi):
    """The actuator model, one member at a time in plain Python (the reference cost)."""
    out = []
    for u, f, x, a, b in zip(pwm, force, length, lo, hi, strict=True):
        d = math.copysign(1.0, u) if u else 0.0
        if abs(u) < p.breakaway_pwm or (d > 0 and x >= b) or (d < 0 and x <= a):
            out.append(0.0)
            continue
        margin = min(abs(u), 1.0) - max(0.0, f * d) / p.stall_force
        out.append(d * max(0.0, margin) * p.free_speed)
    return out


def per_call(fn, seconds=0.3):
    """Median time of one call [s] over a few repeats of ~``seconds`` each."""
    number = max(1, int(seconds / max(timeit.timeit(fn, number=10) / 10, 1e-9)))
    return float(np.median(timeit.repeat(fn, number=number, repeat=5)) / number)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=12)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    m = args.members
    rng = np.random.default_rng(0)
    params = SpiralZipperParams()
    pwm, force = rng.uniform(-1, 1, m), rng.uniform(-100, 200, m)
    length, lo, hi = rng.uniform(0.6, 2.4, m), np.full(m, 0.6), np.full(m, 2.4)
    cell = LoadCell(LoadCellParams(), m, np.random.default_rng(1))
    counter = ToothCounter(ToothCounterParams(), length, np.random.default_rng(2))
    links = RadioLinks(LinkParams(), m, np.random.default_rng(3))
    states = [(i, 0.0, 0.0) for i in range(m)]
    clock = itertools.count(0.0, 1e-3)  # simulated time [s], one step per call

    def link_messages():
        now = next(clock)
        links.send(now, states, 40)
        links.deliver(now + 0.01)

    rows = {
        "extension_rate (compiled)": per_call(
            lambda: extension_rate(params, pwm, force, length, (lo, hi))
        ),
        "extension_rate (Python loop)": per_call(
            lambda: looped_rate(params, pwm, force, length, lo, hi)
        ),
        "LoadCell.update": per_call(lambda: cell.update(next(clock), force)),
        "ToothCounter.count": per_call(lambda: counter.count(length)),
        f"RadioLinks send+deliver ({m} msgs)": per_call(link_messages),
    }
    ratio = rows["extension_rate (Python loop)"] / rows["extension_rate (compiled)"]
    if args.json:
        print(json.dumps({"members": m, "seconds_per_call": rows, "loop_over_compiled": ratio}))
        return
    print(f"{'call':34s} {'us/call':>9s}   ({m} members)")
    for name, seconds in rows.items():
        print(f"{name:34s} {seconds * 1e6:9.2f}")
    print(f"loop / compiled actuator: {ratio:.2f}x")


if __name__ == "__main__":
    main()
