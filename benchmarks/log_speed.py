"""What streaming the MCAP run log costs a control tick, next to the tick itself.

Runs a short two-node grasp trial in the digital twin (the paper's xy circle,
shortened), then, on its recording, times per tick: writing the log as the
runner streams it (every column on its topic and the ROS 2 views), reading it
back into the columns, and the bytes it takes. The twin trial's own time per
tick (physics, modules, controller, and the model build shared out) is the
yardstick: the ratio says how much longer a logged run takes.

    PYTHONPATH=src python benchmarks/log_speed.py [--json] [--repeat 3]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from vtt.core.recorder import Recording
from vtt.core.runlog import LogLayout, read_log, write_recording
from vtt.experiments import manipulation
from vtt.experiments.common import SimParams, TrialSpec
from vtt.truss.library import configuration


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = parser.parse_args()

    spec = TrialSpec(
        "manipulation", "xy_circle/paper/seed1", "paper", 1,
        {"trajectory": "xy_circle", "motion_time": 1.0},
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch)
        trial, write, read = [], [], []
        for _ in range(args.repeat):
            start = time.perf_counter()
            result = manipulation.run_trial(spec, SimParams(), out)
            trial.append(time.perf_counter() - start)
        assert result.recording is not None
        recording = Recording.load(out / result.recording)
        truss = configuration(manipulation.CONFIGURATION)
        layout = LogLayout.of_truss(truss, manipulation.GRASP_NODES[manipulation.CONFIGURATION])
        path = out / "run.mcap"
        for _ in range(args.repeat):
            start = time.perf_counter()
            write_recording(path, layout, recording)
            write.append(time.perf_counter() - start)
            start = time.perf_counter()
            read_log(path)
            read.append(time.perf_counter() - start)
        size = path.stat().st_size
    ticks = len(recording["time"])
    seconds = float(recording["time"][-1] - recording["time"][0])
    per_tick = {
        "twin_tick_ms": 1e3 * min(trial) / ticks,
        "log_write_ms": 1e3 * min(write) / ticks,
        "log_read_ms": 1e3 * min(read) / ticks,
    }
    report = {
        "ticks": ticks,
        "columns": len(recording.signals),
        **per_tick,
        "write_over_twin": per_tick["log_write_ms"] / per_tick["twin_tick_ms"],
        "bytes_per_tick": size / ticks,
        "kilobytes_per_simulated_second": size / 1e3 / seconds,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"{ticks} ticks, {report['columns']} columns (best of {args.repeat})")
    print(f"{'twin tick':<28}{per_tick['twin_tick_ms']:>9.3f} ms")
    print(f"{'log write (streamed)':<28}{per_tick['log_write_ms']:>9.3f} ms")
    print(f"{'log read (columns)':<28}{per_tick['log_read_ms']:>9.3f} ms")
    print(f"{'write / twin tick':<28}{report['write_over_twin']:>9.2f}")
    print(f"{'bytes per tick':<28}{report['bytes_per_tick']:>9.0f}")
    print(f"{'kB per simulated second':<28}{report['kilobytes_per_simulated_second']:>9.1f}")


if __name__ == "__main__":
    main()
