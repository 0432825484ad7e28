"""The firmware fits the board: its heap under MicroPython stays below the ESP32's budget.

Runs tests/mpy/firmware_memory.py (member and master firmware, a host, a plant: joining, a
minute of control, a reboot of the member and its rejoin, a reboot of the master;
``gc.mem_alloc()`` sampled every member tick)
under the MicroPython WebAssembly port, with the packages exactly as
``vtt firmware deploy`` sends them: ``.mpy`` files compiled by mpy-cross for the version
the interpreter reports when asked the same question deploy asks a board.

The budget, for an ESP32-PICO-KIT v4 (ESP32, 520 KB SRAM, no PSRAM) running the
ESP32_GENERIC MicroPython image: MicroPython's ESP32 port starts its Python heap at
56 KiB and grows it on demand into the ESP-IDF heap; ports/esp32/mpconfigport.h
(``MICROPY_GC_INITIAL_HEAP_SIZE``, since MicroPython 1.22) says that size is "chosen so
they can grow the heap once (double it) and still have enough internal RAM to start
WiFi and make a HTTPS request". So the firmware may use two such areas, 112 KiB, less
16 KiB that the board spends and the rig cannot see (the frozen ``_boot.py`` and its
filesystem, the ESP-NOW receive buffer, file buffers when the config is saved).
Fragmentation is not modelled: a heap that holds the peak in total may still fail to
find one large enough free block; that risk is stated in docs/firmware.md, not tested.
"""

import os
import re
import subprocess

import pytest
from test_micropython import ROOT, RUNNER, _node

from vtt import firmware
from vtt.backends.robot import Robot, RobotModule, keygen

INITIAL_HEAP = 56 * 1024  # [bytes] MICROPY_GC_INITIAL_HEAP_SIZE of the ESP32 port
BOARD_RESERVE = 16 * 1024  # [bytes] what the board allocates outside the rig's view
HEAP_BUDGET = 2 * INITIAL_HEAP - BOARD_RESERVE  # [bytes] 98 304
RIG = ROOT / "tests" / "mpy" / "firmware_memory.py"
CONTROL_TICKS = 6000  # a minute of 10 ms member ticks
STATES_PER_MINUTE = 3000  # 50 Hz reports


def _run(node, test_file, env=None, timeout=600):
    return subprocess.run(
        [node, str(RUNNER), str(test_file)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.fixture(scope="module")
def rig_output(tmp_path_factory):
    node = _node()
    tmp = tmp_path_factory.mktemp("heap")
    probe = tmp / "test_board_query.py"
    probe.write_text(f"def test_board_query():\n    {firmware.BOARD_QUERY}\n")
    asked = _run(node, probe, timeout=120)
    assert asked.returncode == 0, asked.stdout + asked.stderr
    board = firmware.BoardInfo.parse(asked.stdout.splitlines()[0])
    robot = Robot(1, (RobotModule(bytes(6), "m0"),), key_file=keygen(tmp / "robot.key"))
    device = tmp / "device"
    device.mkdir()
    firmware.device_files(robot, "member", bytes(6), device, board)
    result = _run(node, RIG, {**os.environ, "MPY_LIB_DIR": str(device)})
    output = result.stdout + result.stderr
    assert result.returncode == 0 and "mpy: 1 passed, 0 failed" in result.stdout, output
    return board, result.stdout


def _facts(stdout, prefix):
    return {
        m.group(1): m.group(2).split()
        for m in re.finditer(rf"^{prefix}: (\w+) (.*)$", stdout, re.MULTILINE)
    }


def test_the_rig_ran_the_precompiled_firmware_through_every_phase(rig_output):
    board, stdout = rig_output
    rig = _facts(stdout, "rig")
    assert rig["implementation"] == ["micropython", str(board.mpy_version)]
    assert rig["mpy_loaded"] == ["1"]  # every vtt module came from a .mpy file
    assert rig["boots"] == ["2"] and rig["boot_count"] == ["2"]  # the member rebooted
    assert rig["master_boots"] == ["2"]  # and the master
    assert int(rig["states_after_master_reboot"][0]) >= 240  # 5 s at 50 Hz, through it
    assert int(rig["welcomes"][0]) >= 2  # joined, then joined again after the reboot
    assert int(rig["states_in_control"][0]) >= STATES_PER_MINUTE - 5
    assert int(rig["samples"][0]) >= CONTROL_TICKS
    assert float(rig["length_after_zero"][0]) == pytest.approx(1.2, abs=1e-6)


def test_peak_heap_stays_below_the_esp32_budget(rig_output):
    _board, stdout = rig_output
    heap = _facts(stdout, "heap")
    phases = [phase for phase in heap if phase != "baseline"]  # in the order they ran
    assert {"import", "join", "control", "reboot", "master_reboot"} <= set(phases)
    peaks = {phase: int(heap[phase][0]) for phase in phases}
    live = {phase: int(heap[phase][1]) for phase in phases}
    print("\n".join(f"{p:>13}: peak {peaks[p]:6d} B, live {live[p]:6d} B" for p in phases))
    assert all(live[p] <= peaks[p] for p in phases)
    assert max(peaks.values()) < HEAP_BUDGET, (peaks, HEAP_BUDGET)
