"""The emulator: the real firmware and the real bridge around the digital twin's physics.

host (:class:`~vtt.backends.bridge.HardwareBackend`, pyserial) -> pseudo-terminal
-> master firmware (:mod:`vttfw.master`) -> simulated ESP-NOW
(:class:`vtt.sim.link.RadioLinks`, one link per direction and module) -> member
firmware (:mod:`vttfw.member`, on :class:`vttfw.hw.MemberBoard`) -> stand-in
``machine``/``espnow``/``network`` (:mod:`vttfw.fake_hw`, the firmware tests' own)
-> simulated actuators and sensors (:class:`vtt.sim.backend.TrussPlant`).

Every part runs on one simulated clock, in one thread: the bridge's clock is
:class:`EmulatorClock`, whose ``wait_until`` runs the robot up to the
deadline, one module period at a time, keeping both ends of the serial line
in step (each period first takes in every byte the host has written, and
ends once the host has read every byte the master wrote). So a run is
deterministic for a seed and as fast as the code, not real time.

:meth:`Emulator.serve` runs the robot in real time instead, for a host in
another process (``vtt emulate``, then ``vtt run TASK --backend ROBOT.yaml --port
PORT``): each module period takes in whatever the host has written by then and
waits for the wall clock; :meth:`Emulator.write_robot` writes the robot file and
key such a host needs.

Within one module period of length T starting at t:

1. each module polls once, at t: frames arrived by t, then its tick (sensors
   of the plant at t, PWM out) and, every report period, its state;
2. the master polls every millisecond of [t, t + T): serial in, radio in
   (module frames arrived by then), radio out, serial out;
3. the plant steps T with the PWM held.

Every frame, either way, goes over one channel (:func:`vtt.sim.link.robot_links`'
model: airtime at the robot's PHY rate, contention, collisions), handed over in time
order: the modules' at t (each at its own phase within the period: the modules poll
in lockstep here, the robot's each tick on their own clock), the master's at its
poll. The master's broadcast (the command frame) is one frame for every module,
neither acknowledged nor retried, as its unicast frames (a welcome) are here too.

Faults (:class:`Faults`, or the methods of :class:`Emulator`): radio loss,
delay, reordering, duplication (the link parameters), corruption of radio
frames and of serial bytes, a module reboot (its counter restarts at 0, its
flash keeps its config), a stuck or saturated load cell.
"""

from __future__ import annotations

import hashlib
import math
import os
import select
import stat
import time
import tty
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from vtt.backends.bridge import HardwareBackend, SerialHost
from vtt.backends.robot import FORMAT as ROBOT_FORMAT
from vtt.backends.robot import Robot, RobotModule, format_mac
from vtt.core.backend import FAULT_KINDS, Backend, InjectedFault, LinkStatistics, SceneControl
from vtt.core.recorder import Column
from vtt.core.signals import MemberCommand, ModuleSettings, Observation
from vtt.errors import BackendError
from vtt.sim.backend import SimParams, TrussPlant, module_overrides
from vtt.sim.link import RadioLinks, module_clocks
from vtt.sim.scene import Scene
from vttfw.fake_hw import FakeMachine, FakeRadio, HX711Chip
from vttfw.hw import MASTER_PINS, MEMBER_PINS, Clock, MasterBoard, MemberBoard
from vttfw.master import MasterFirmware
from vttfw.member import MemberFirmware
from vttmod.modes import STATUS_FAULTS
from vttmod.sensing import HX711_MAX
from vttmod.serial_link import BROADCAST_MAC

MASTER_MAC = bytes.fromhex("020000000000")
SYNC_TIMEOUT = 2.0  # [s] of wall time to wait for bytes to cross the pty before giving up
MASTER_POLL_MS = 1  # the master polls every millisecond of simulated time


def module_mac(slot: int) -> bytes:
    """Locally administered MAC of emulated module ``slot``: 02:00:00:00:00:(slot+1)."""
    return bytes([2, 0, 0, 0, 0, slot + 1])


@dataclass(frozen=True)
class Faults:
    """Faults beyond the link model's loss, delay, reordering and duplication.

    Attributes:
        radio_corruption: Probability that a delivered radio frame has one byte flipped.
        serial_corruption: Probability per serial chunk (master -> host) that one
            byte is flipped.
    """

    radio_corruption: float = 0.0
    serial_corruption: float = 0.0


class _Flash:
    """A module's config file, kept across its reboots."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.values = dict(values)
        self.saves = 0

    def load(self) -> dict[str, Any]:
        return dict(self.values)

    def save(self, values: Mapping[str, Any]) -> None:
        self.values = dict(values)
        self.saves += 1


class _Electronics:
    """One module's HX711, photointerrupter counter and motor driver on the plant's signals:
    the stand-in hardware of :mod:`vttfw.fake_hw` (the firmware tests' too), wired to the
    twin. The board (pins, PWM) is new at each boot; the sensors are the plant's."""

    def __init__(self, emulator: Emulator, index: int) -> None:
        self.emulator = emulator
        self.index = index
        self.pins = MEMBER_PINS
        self.count_at_boot = 0
        self.load_fault: str | None = None
        self.stuck_value = 0
        self.extra_counts = 0
        self.board = FakeMachine()

    def raw_load(self) -> int:
        if self.load_fault == "stuck":
            return self.stuck_value
        if self.load_fault == "saturated":
            return HX711_MAX
        return int(self.emulator.plant.sense()[0][self.index]) + self.extra_counts

    def counts(self) -> int:
        return int(self.emulator.plant.sense()[1][self.index]) - self.count_at_boot

    def boot(self) -> FakeMachine:
        """A fresh board (a new program starts) with the load cell's HX711 on its pins and
        the photointerrupters on its pulse counter."""
        self.board = FakeMachine(encoder=self.counts)
        pins = self.pins
        HX711Chip(self.board, pins["hx711_dout"], pins["hx711_sck"], source=self.raw_load)
        return self.board

    def stop_motor(self) -> None:
        """The power is cut: no drive whatever the program last set."""
        self.board.reset()

    @property
    def pwm(self) -> float:
        direction = self.board.pins.get(self.pins["motor_dir"])
        sign = 1.0 if direction is not None and direction.level else -1.0
        return sign * self.board.duty(self.pins["motor_pwm"]) / 65535.0


class _PtySerial:
    """The master's end of the pseudo-terminal."""

    def __init__(self, emulator: Emulator, fd: int) -> None:
        self.emulator = emulator
        self.fd = fd
        self.buffer = bytearray()
        self.received = 0
        self.written = 0

    def take_in(self, expected: int) -> None:
        """Read from the pty until ``expected`` bytes have come in all told."""
        deadline = time.monotonic() + SYNC_TIMEOUT
        while self.received < expected:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                raise BackendError(
                    f"emulator: {expected - self.received} bytes from the host did not cross "
                    "the pseudo-terminal"
                )
            data = os.read(self.fd, 65536)
            self.received += len(data)
            self.buffer.extend(data)

    def take_available(self) -> None:
        """Read whatever the host has written by now (a host in real time, elsewhere)."""
        while select.select([self.fd], [], [], 0.0)[0]:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                return
            except OSError:  # no host has the port open (EIO): nothing to read
                return
            if not data:
                return
            self.received += len(data)
            self.buffer.extend(data)

    def read(self) -> bytes:
        data = bytes(self.buffer)
        self.buffer.clear()
        return data

    def write(self, data: bytes) -> None:
        data = self.emulator._corrupt_serial(bytes(data))
        try:
            self.written += os.write(self.fd, data)
        except BlockingIOError:  # the host has not read for a long time: a UART overruns
            pass


class _Module:
    """One emulated member module: electronics, radio node, flash, firmware."""

    def __init__(self, emulator: Emulator, index: int, settings: dict[str, Any]) -> None:
        self.index = index
        self.mac = module_mac(index)
        self.electronics = _Electronics(emulator, index)
        self.air = FakeRadio(self.mac, lambda *sent: emulator._radio_send(*sent))
        self.flash = _Flash(settings)
        self.emulator = emulator
        self.powered = True
        self.boot()

    def boot(self) -> None:
        """Start the firmware. At the first boot the counter reads the plant's count (the
        calibration of ``TrussPlant.module_config``); after a reboot it starts from 0."""
        emulator = self.emulator
        if hasattr(self, "firmware"):
            self.electronics.count_at_boot += self.electronics.counts()
        board = MemberBoard(
            machine=self.electronics.boot(),
            espnow=self.air.espnow,
            network=self.air.network,
            clock=Clock(emulator.now_ms),
            random=emulator.random_bytes,
        )
        board.config_file = self.flash
        self.air.inbox.clear()
        self.firmware = MemberFirmware(board, emulator.key)


class LinkBurst:
    """A radio link during a burst of loss: every frame sent before ``until`` [s] on
    ``clock`` is lost; frames already in the air still arrive. An ideal link (``links``
    None) carries the frames sent after the burst at once, as it did before."""

    def __init__(self, links: Any, until: float, clock: Callable[[], float]) -> None:
        self.links, self.until, self.clock = links, until, clock
        self._ideal: list[tuple[int, Any]] = []  # (member index, message) in flight

    def send(self, now: float, messages: list, size: int, members: list[int] | None = None) -> None:
        if self.clock() < self.until - 1e-9:
            return
        if self.links is not None:
            self.links.send(now, messages, size, members)
            return
        targets = range(len(messages)) if members is None else members
        self._ideal.extend(zip(targets, messages, strict=True))

    def deliver(self, now: float) -> list:
        if self.links is not None:
            return self.links.deliver(now)
        arrived, self._ideal = self._ideal, []
        return arrived

    def next_arrival(self) -> float:
        if self.links is not None:
            return self.links.next_arrival()
        return -math.inf if self._ideal else math.inf

    def __getattr__(self, name: str) -> Any:  # statistics and the rest: the link's own
        return getattr(self.links, name)


def burst(links: Any, until: float, clock: Callable[[], float]) -> LinkBurst:
    """``links`` lost until ``until`` [s]: a burst started, or one under way lengthened."""
    if isinstance(links, LinkBurst):
        links.until = max(links.until, until)
        return links
    return LinkBurst(links, until, clock)


class Emulator:
    """The robot's firmware on the digital twin, with a pty for the host's serial port.

    Args:
        scene: What to simulate.
        params: Plant, link and module settings (as for
            :class:`~vtt.sim.backend.SimBackend`); ``params.module`` overrides every
            module's stored config.
        seed: Seed of the plant, the radio links, the faults and the modules' RNG.
        robot_id: Robot id of the emulated robot.
        faults: Faults beyond the link model.
    """

    def __init__(
        self,
        scene: Scene,
        params: SimParams | None = None,
        seed: int = 0,
        robot_id: int = 1,
        faults: Faults | None = None,
    ) -> None:
        self.params = params = params or SimParams()
        self.faults = faults or Faults()
        self.plant = TrussPlant(scene, params.plant, seed)
        self.period = params.plant.module_period
        self.period_ms = int(round(self.period * 1000))
        if abs(self.period_ms - self.period * 1000) > 1e-9 or self.period_ms < 1:
            raise BackendError(f"module period {self.period} s must be a whole number of ms")
        self.key = hashlib.sha256(b"vtt emulator key %d" % seed).digest()
        self.robot_id = robot_id
        self._rng = np.random.default_rng([seed, 2])
        names = self.plant.member_names
        down_rng, up_rng, clock_rng = np.random.default_rng([seed, 1]).spawn(3)
        link = params.link
        self._down: RadioLinks | LinkBurst | None  # a burst of loss wraps the link
        self._up: RadioLinks | LinkBurst | None
        # The master is one sender of every down frame; each module one of its up frames.
        # Their sends wait for each other's ACKs (sync), so nothing is dropped: deep MACs.
        # The modules poll in lockstep here; on the robot each ticks at its own phase, so
        # their frames reach the channel at the twin's module phases, not at one instant
        # (where every report would collide with every other).
        m = len(names)
        self._down = self._up = None
        if link is not None:
            self._down = RadioLinks(link, m, down_rng, batched=True, unicast=False, depth=64)
            self._up = RadioLinks(link, m, up_rng, share=self._down,
                                  send_clock=module_clocks(m, clock_rng, self.period))  # fmt: skip
        report_ms = int(round(params.report_period * 1000))
        self.modules = []
        for i in range(len(names)):
            config = {**self.plant.module_config(i), **params.module}
            settings = {
                "role": "member",
                "robot_id": robot_id,
                "member": names[i],
                "report_period_ms": report_ms,
                "module": config,
            }
            self.modules.append(_Module(self, i, settings))
        self._by_mac = {m.mac: m for m in self.modules}
        self.master_air = FakeRadio(MASTER_MAC, lambda *sent: self._radio_send(*sent))
        self._pty_master, self._pty_slave = os.openpty()
        tty.setraw(self._pty_slave)
        os.set_blocking(self._pty_master, False)
        self.port = os.ttyname(self._pty_slave)
        self.serial = _PtySerial(self, self._pty_master)
        self._master_ms = 0
        self.reset_master()

    def reset_master(self) -> None:
        """Reboot the master: a new program that has lost its peer table and armed stop."""
        self.master = MasterFirmware(
            MasterBoard(
                machine=_button_board(),
                espnow=self.master_air.espnow,
                network=self.master_air.network,
                clock=Clock(lambda: self._master_ms),
                serial=self.serial,
            )
        )

    @property
    def robot(self) -> Robot:
        """The robot file of the emulated robot."""
        modules = tuple(
            RobotModule(
                m.mac, name, {"metres_per_count": self.plant.module_config(i)["metres_per_count"]}
            )
            for i, (m, name) in enumerate(zip(self.modules, self.plant.member_names, strict=True))
        )
        return Robot(self.robot_id, modules, master=MASTER_MAC)

    @property
    def time(self) -> float:
        return self.plant.time

    def now_ms(self) -> int:
        return int(round(self.plant.time * 1000))

    def random_bytes(self, n: int) -> bytes:
        return self._rng.bytes(n)

    # --- the radio ----------------------------------------------------------------------
    def _radio_send(self, sender: bytes, to: bytes, frame: bytes) -> bool:
        now = self._master_ms / 1000.0 if sender == MASTER_MAC else self.plant.time
        if sender == MASTER_MAC:
            found = self._by_mac.get(to)
            if to != BROADCAST_MAC and found is None:
                return False  # unicast to nobody: no acknowledgement
            targets = self.modules if found is None else [found]
            self._carry(self._down, now, (sender, frame), [m.air for m in targets],
                        [m.index for m in targets])  # fmt: skip
            return True
        module = self._by_mac[sender]
        self._carry(self._up, now, (sender, frame), [self.master_air], [module.index])
        return True

    def _carry(self, links, now, message, receivers, indices) -> None:
        """``message`` to ``receivers`` (over ``links``, one frame to its links ``indices``)."""
        if links is None:
            for receiver in receivers:
                receiver.inbox.append(self._corrupt_radio(message))
        else:
            links.send(now, [message] * len(indices), len(message[1]), indices)

    def _deliver(self, links, now, receivers) -> None:
        """Hand what arrived on ``links`` by ``now`` to ``receivers(module index)``."""
        if links is not None:
            for index, message in links.deliver(now):
                receivers(index).inbox.append(self._corrupt_radio(message))

    def _corrupt_radio(self, message):
        if self.faults.radio_corruption and self._rng.random() < self.faults.radio_corruption:
            sender, frame = message
            frame = bytearray(frame)
            frame[int(self._rng.integers(len(frame)))] ^= 1 << int(self._rng.integers(8))
            return sender, bytes(frame)
        return message

    def _corrupt_serial(self, data: bytes) -> bytes:
        rate = self.faults.serial_corruption
        if data and rate and self._rng.random() < rate:
            flipped = bytearray(data)
            flipped[int(self._rng.integers(len(data)))] ^= 1 << int(self._rng.integers(8))
            return bytes(flipped)
        return data

    # --- time -------------------------------------------------------------------------
    def step_period(self, host: SerialHost | None = None) -> None:
        """Run one module period (see the module docstring)."""
        if host is not None:
            self.serial.take_in(host.bytes_written)
        start_ms = self.now_ms()
        self._deliver(self._down, self.plant.time, lambda index: self.modules[index].air)
        for module in self.modules:
            if module.powered:
                module.firmware.poll()
            else:
                module.air.inbox.clear()
        for ms in range(start_ms, start_ms + self.period_ms, MASTER_POLL_MS):
            self._master_ms = ms
            self._deliver(self._up, ms / 1000.0, lambda _: self.master_air)
            self.master.poll()
        self.plant.actuate(np.array([m.electronics.pwm for m in self.modules]))
        self.plant.step_period()
        self._master_ms = self.now_ms()
        if host is not None:
            self._hand_over(host)

    def _hand_over(self, host: SerialHost) -> None:
        deadline = time.monotonic() + SYNC_TIMEOUT
        while host.bytes_read < self.serial.written:
            host.pump()
            if time.monotonic() > deadline:
                raise BackendError(
                    f"emulator: {self.serial.written - host.bytes_read} bytes from the master "
                    "did not reach the host"
                )

    def run_until(self, deadline: float, host: SerialHost | None = None) -> None:
        while self.plant.time < deadline - 1e-9:
            self.step_period(host)
        self.plant.monitor.check(self.plant.data)

    def serve(
        self,
        duration: float = math.inf,
        stopped: Callable[[], bool] = lambda: False,
        on_period: Callable[[float], None] | None = None,
    ) -> ServeReport:
        """Run the robot in real time for ``duration`` [s] or until ``stopped()``, for a
        host elsewhere on :attr:`port`: each module period takes in what the host wrote by
        then, runs (the master polls every millisecond of it), and waits for the wall
        clock. A period that ends late is not made up by running faster later: the
        robot's clock keeps its own pace behind the wall's. ``on_period(t)`` is called
        after each period (faults due, a progress line)."""
        start = time.monotonic()
        due = start
        periods = late = 0
        worst = 0.0
        while self.plant.time < duration - 1e-9 and not stopped():
            self.serial.take_available()
            self.step_period()
            if on_period is not None:
                on_period(self.plant.time)
            periods += 1
            due += self.period
            lag = time.monotonic() - due
            if lag > 0.0:
                late += 1
                worst = max(worst, lag)
                due = time.monotonic()  # start the next period now: no burst to catch up
            else:
                time.sleep(-lag)
        self.plant.monitor.check(self.plant.data)
        return ServeReport(periods, late, worst, time.monotonic() - start)

    def write_robot(self, folder: str | Path) -> Path:
        """The robot file (``robot.yaml``) and key (``robot.key``, owner-only) of the
        emulated robot in ``folder``, for a host in another process; returns the file."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        key = folder / "robot.key"
        fd = os.open(key, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, stat.S_IRUSR | stat.S_IWUSR)
        with os.fdopen(fd, "w") as f:
            f.write(self.key.hex() + "\n")
        robot = self.robot
        data = {
            "format": ROBOT_FORMAT,
            "robot_id": robot.robot_id,
            "key_file": key.name,
            "master": format_mac(MASTER_MAC),
            "modules": {format_mac(m.mac): {"member": m.member, **m.config} for m in robot.modules},
        }
        path = folder / "robot.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    # --- faults -------------------------------------------------------------------------
    def reboot(self, member: str) -> None:
        """Power-cycle the module of ``member``: new program, counter from 0, same flash."""
        self._module(member).boot()

    def power(self, member: str, on: bool) -> None:
        """Cut (False) or restore (True) the power of ``member``'s module; restoring boots it.
        Unpowered, the motor stops and the module neither hears nor sends."""
        module = self._module(member)
        if on and not module.powered:
            module.boot()
        module.powered = on
        if not on:
            module.electronics.stop_motor()

    def link_loss(self, duration: float) -> None:
        """Lose every radio frame sent, either way, for the next ``duration`` [s]."""
        until = self.plant.time + duration

        def clock() -> float:
            return self.plant.time

        self._down, self._up = burst(self._down, until, clock), burst(self._up, until, clock)

    def inject(self, fault: InjectedFault) -> None:
        """``fault`` (any of :data:`~vtt.core.backend.FAULT_KINDS`) in the robot now: its
        electronics, its power or its radio."""
        member = fault.member
        if fault.kind == "link_loss":
            self.link_loss(fault.duration)
            return
        assert member is not None  # every kind but link_loss names one
        if fault.kind in ("load_cell_stuck", "load_cell_saturated"):
            self.set_load_cell(member, fault.kind.removeprefix("load_cell_"))
        elif fault.kind == "power_off":
            self.power(member, False)
        elif fault.kind == "reboot":
            self.reboot(member)

    def inject_serial(self, data: bytes) -> None:
        """Put raw ``data`` on the line from the master to the host (noise, test frames)."""
        self.serial.write(data)

    def add_load(self, member: str, newtons: float) -> None:
        """An extra force on ``member``'s load cell [N] (someone leans on the member), held
        until set back to 0; the reading only, the physics do not feel it."""
        module = self._module(member)
        # the load cell's true scale, not the module's belief: a calibration must find it
        per_count = self.plant.module_config(module.index)["newtons_per_count"]
        module.electronics.extra_counts = int(round(newtons / per_count))

    def set_load_cell(self, member: str, fault: str | None) -> None:
        """``"stuck"`` (frozen at the present reading), ``"saturated"`` (the HX711's top
        code), or None (healthy)."""
        if fault not in (None, "stuck", "saturated"):
            raise BackendError(f"load cell fault {fault!r}; valid: None, 'stuck', 'saturated'")
        electronics = self._module(member).electronics
        electronics.stuck_value = electronics.raw_load()
        electronics.load_fault = fault

    def deploy(self, values: Mapping[str, float]) -> None:
        """Write module config ``values`` (:class:`~vttmod.module.ModuleConfig` fields) into
        every module's flash, as ``vtt firmware deploy`` does, and let each running program
        take them up in place, as it takes new gains from the radio: readings, faults,
        session and join are kept, so the robot is not discovered again."""
        for module in self.modules:
            # the firmware's own path for a new config: merge, rebuild the module logic
            # with its readings, hold until the next command, save to the flash
            module.firmware._reconfigure(dict(values))  # noqa: SLF001 - the deploy's effect

    def module_firmware(self, member: str) -> MemberFirmware:
        return self._module(member).firmware

    def _module(self, member: str) -> _Module:
        names = self.plant.member_names
        if member not in names:
            raise BackendError(f"unknown member {member!r}; members: {list(names)}")
        return self.modules[names.index(member)]

    def close(self) -> None:
        for fd in (self._pty_master, self._pty_slave):
            try:
                os.close(fd)
            except OSError:
                pass


def _button_board() -> FakeMachine:
    """The master's board: only a stop button, never pressed (the pull-up reads 1)."""
    board = FakeMachine()
    board.Pin(MASTER_PINS["stop_button"]).level = 1
    return board


class ServeReport(NamedTuple):
    """How :meth:`Emulator.serve` kept to real time.

    Attributes:
        periods: Module periods run.
        late: Periods that ended after their wall-clock deadline.
        worst_lag: The largest lag behind the wall clock at a period's end [s].
        wall: Wall time served [s].
    """

    periods: int
    late: int
    worst_lag: float
    wall: float


class EmulatorClock:
    """The bridge's clock on the emulator: waiting runs the emulated robot."""

    def __init__(self, emulator: Emulator) -> None:
        self.emulator = emulator

    def now(self) -> float:
        return self.emulator.time

    def wait_until(self, deadline: float, host: SerialHost) -> None:
        self.emulator.run_until(deadline, host)


class EmulatorBackend(Backend):
    """The hardware bridge driving the emulated robot: the whole chain behind one backend.

    Args:
        scene, params, seed: As for :class:`~vtt.sim.backend.SimBackend`.
        faults: Faults beyond the link model (:class:`Faults`).
        bridge_options: Keyword arguments of :class:`HardwareBackend`
            (``state_timeout``, ``discovery_timeout``...).

    :meth:`configure` before the run starts writes every setting into the modules'
    flash, as ``vtt firmware deploy`` does on the robot, and the running modules take
    it up in place (:meth:`Emulator.deploy`: no second power-up, no second
    discovery); once the run has started, only the gains can change, over the radio.
    """

    def __init__(
        self,
        scene: Scene,
        params: SimParams | None = None,
        seed: int = 0,
        faults: Faults | None = None,
        **bridge_options: Any,
    ) -> None:
        self.fault_kinds = tuple(FAULT_KINDS)
        self._started = False
        params = params or SimParams()
        self.emulator = Emulator(scene, params, seed, faults=faults)
        try:
            self.bridge = HardwareBackend(
                self.emulator.robot,
                self.emulator.port,
                self.emulator.key,
                members=self.emulator.plant.member_names,
                clock=EmulatorClock(self.emulator),
                **{"timestep": params.plant.module_period, **bridge_options},
            )
        except BaseException:
            self.emulator.close()
            raise
        self.timestep = self.bridge.timestep

    @property
    def member_names(self) -> tuple[str, ...]:
        return self.bridge.member_names

    @property
    def time(self) -> float:
        return self.emulator.time

    def read(self) -> Observation:
        observation = self.bridge.read()
        return replace(observation, time=self.emulator.time)

    def write(self, commands: Mapping[str, MemberCommand]) -> None:
        self.bridge.write(commands)

    def advance(self, duration: float) -> None:
        self._started = True
        self.bridge.advance(duration)

    def stop(self) -> None:
        self.bridge.stop()

    def configure(self, settings: ModuleSettings) -> None:
        if self._started:
            self.bridge.configure(settings)
            return
        overrides = module_overrides(settings, self.emulator.params.plant.actuator)
        self.emulator.deploy(overrides)

    def reset_faults(self, members: Sequence[str] | None = None, mask: int = STATUS_FAULTS) -> None:
        self.bridge.reset_faults(members, mask)

    def tare(self, members: Sequence[str] | None = None) -> None:
        self.bridge.tare(members)

    def zero_length(self, lengths: Mapping[str, float]) -> None:
        self.bridge.zero_length(lengths)

    @property
    def scene(self) -> SceneControl:
        return self.emulator.plant.scene_control

    def inject(self, fault: InjectedFault) -> None:
        """``fault`` in the emulated robot: its electronics, its power or its radio."""
        self.check_injectable(fault.kind)
        self.emulator.inject(fault)

    def record_columns(self) -> tuple[Column, ...]:
        return self.emulator.plant.record_columns()

    def record(self) -> dict[str, Any]:
        return self.emulator.plant.record()

    def load_cell_nodes(self) -> Mapping[str, str]:
        return self.emulator.plant.cell_nodes

    def link_statistics(self) -> LinkStatistics:
        return self.bridge.link_statistics()

    def close(self) -> None:
        self.bridge.close()
        self.emulator.close()
