"""Host loop latency and jitter through the emulator chain, and codec throughput.

Chain: bridge -> pty -> master firmware -> simulated ESP-NOW -> module firmware ->
digital twin, and back. For the tetrahedron (6 modules) at the 50 Hz control rate it
measures, side by side in one run:

- wall time of one control tick (write, advance 20 ms, read) through the emulator and
  through the direct simulation (``SimBackend``), their ratio, and the tick's jitter;
- the command round trip in simulated time (command sent -> first state that reports it),
  against the 20 ms control period;
- encode + decode throughput of the batched command frame and the state frame, against the
  radio's budget (one command frame per tick and one state per module per report period).

    python benchmarks/emulator_speed.py [--seconds 4] [--json]
"""

import argparse
import json
import time

import numpy as np

from vtt.backends.emulator import EmulatorBackend
from vtt.core.signals import MemberCommand
from vtt.sim.backend import SimBackend
from vtt.sim.link import LinkParams
from vtt.sim.scene import Scene
from vtt.truss.library import configuration
from vttmod import protocol as p
from vttmod.modes import MODE_FORCE

CONTROL_PERIOD = 0.02


def tick_times(backend, seconds):
    commands = {
        name: MemberCommand.length_mode(backend.read().modules[name].length)
        for name in backend.member_names
    }
    times = []
    for _ in range(int(seconds / CONTROL_PERIOD)):
        t0 = time.perf_counter()
        backend.write(commands)
        backend.advance(CONTROL_PERIOD)
        backend.read()
        times.append(time.perf_counter() - t0)
    return np.array(times)


def codec_rate(modules, seconds=0.5):
    host = p.HostLink(b"k" * 32, 1, b"epoch-00")
    module = p.ModuleLink(b"k" * 32, 1, b"\x02\x00\x00\x00\x00\x01")
    opened = host.open(module.hello(1, 1, b"12345678"))
    module.open(host.welcome(opened[3][0], 0, opened[3][3], b"session0"))
    entries = [(i, MODE_FORCE, 10.0 + i, 0.01) for i in range(modules)]
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        module.open(host.command(entries))
        n += 1
    command = n / (time.perf_counter() - t0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        host.open(module.state(1000, 12.5, 0.25, MODE_FORCE, 0, n))
        n += 1
    state = n / (time.perf_counter() - t0)
    return command, state, len(host.command(entries))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per run")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    scene = Scene(configuration("tetrahedron"))
    direct = SimBackend(scene, seed=0)
    direct_times = tick_times(direct, args.seconds)
    emulated = EmulatorBackend(scene, seed=0)
    emulated_times = tick_times(emulated, args.seconds)
    stats = emulated.link_statistics()
    trips = [m.round_trip_median for m in stats.members.values()]
    trips95 = [m.round_trip_p95 for m in stats.members.values()]
    emulated.close()
    modules = len(emulated.member_names)
    command_rate, state_rate, command_bytes = codec_rate(modules)
    link = LinkParams()
    airtime = (
        link.airtime(command_bytes) / CONTROL_PERIOD
        + modules * link.airtime(p.HEADER_SIZE + 21 + 8) / 0.02
    )
    rows = {
        "tick_direct_ms": 1e3 * float(np.median(direct_times)),
        "tick_emulated_ms": 1e3 * float(np.median(emulated_times)),
        "tick_emulated_p99_ms": 1e3 * float(np.percentile(emulated_times, 99)),
        "tick_emulated_jitter_ms": 1e3 * float(np.std(emulated_times)),
        "emulated_over_direct": float(np.median(emulated_times) / np.median(direct_times)),
        "emulated_real_time_factor": CONTROL_PERIOD / float(np.median(emulated_times)),
        "round_trip_sim_ms": 1e3 * float(np.median(trips)),
        "round_trip_sim_p95_ms": 1e3 * float(np.max(trips95)),
        "command_frames_per_s": command_rate,
        "state_frames_per_s": state_rate,
        "command_frame_bytes": command_bytes,
        "codec_needed_command_per_s": 1 / CONTROL_PERIOD,
        "codec_needed_state_per_s": modules / 0.02,
        "radio_airtime_fraction": airtime,
    }
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"tetrahedron, {modules} modules, {args.seconds:g} s simulated, 50 Hz control")
    for key, value in rows.items():
        print(f"  {key:32s} {value:12.3f}")


if __name__ == "__main__":
    main()
