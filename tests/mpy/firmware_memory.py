"""The member and master firmware's heap under MicroPython: joining, a minute of control,
a reboot of the member and its rejoin, a reboot of the master, with ``gc.mem_alloc()``
sampled every member tick.

Run by tests/test_firmware_memory.py under the MicroPython WebAssembly port, with the
firmware packages precompiled to ``.mpy`` as ``vtt firmware deploy`` sends them
(``MPY_LIB_DIR``). Not a ``test_*.py`` file: the generic runner of tests/mpy would load
the packages as source.

How the heap is measured: the WebAssembly port collects only when a call from JavaScript
returns (ports/webassembly/main.c), so the test is a generator that the runner steps once
per member tick (10 ms); at the end of each the rig reads ``gc.mem_alloc()`` and asks for a
collection, which runs as the step returns. A sample therefore counts the live objects plus
everything allocated during the tick, an upper bound of what the heap held at any instant
of it. The baseline, taken before the firmware is
imported, holds only the interpreter, the stand-in hardware modules and this rig's
code, so the peak minus the baseline is what the firmware itself (and the host side
of the rig, which is counted too: an over-estimate) needs. Member, master and host
share one heap here; each board alone needs less.

Prints one ``heap: PHASE PEAK_BYTES LIVE_BYTES`` line per phase (live: the largest heap
right after a collection, -1 where the phase has no ticks), ``heap: baseline BYTES`` and
``rig: NAME VALUE`` facts for the test to check that every phase really happened.
"""

import gc
import sys

from vttfw.fake_hw import FakeMachine, FakeRadio, HX711Chip

KEY = b"memory test key, 32 bytes long.."
ROBOT = 5
SLOT = 0
MODULE_MAC = b"\x24\x0a\xc4\x00\x00\x01"
MASTER_MAC = b"\x24\x0a\xc4\x00\x00\xaa"
TARE = 1000  # raw HX711 counts at zero force
METRES_PER_COUNT = 0.67e-3 / 4  # vttmod.sensing's default
NEWTONS_PER_COUNT = 1.0 / 4380.0
SPRING = 2000.0  # [N/m] what the member pushes against, from its rest length on
REST_LENGTH = 1.0  # [m]
FREE_SPEED = 118.0 / 60.0 * 0.0254  # [m/s] at full PWM
CONTROL_MS = 60000  # the minute of control
AFTER_REBOOT_MS = 5000
HOST_PERIOD_MS = 20  # the host's control period
PHASES = (
    "import",
    "boot",
    "join",
    "control",
    "reboot",
    "after_reboot",
    "master_reboot",
    "after_master_reboot",
)


class Heap:
    """Peak of ``gc.mem_alloc()`` above ``baseline`` [bytes], per phase."""

    def __init__(self, baseline):
        self.baseline = baseline
        self.peaks = {}
        self.live = {}  # the heap right after a collection: what survives a tick
        self.samples = 0

    def note_live(self, phase):
        """Record the heap at the start of a step (just collected)."""
        used = gc.mem_alloc() - self.baseline
        if used > self.live.get(phase, -1):
            self.live[phase] = used

    def sample(self, phase):
        """Record the heap in use; the collection runs once this step returns to JavaScript
        (the caller yields next)."""
        used = gc.mem_alloc() - self.baseline
        if used > self.peaks.get(phase, -1):
            self.peaks[phase] = used
        self.samples += 1
        gc.collect()


class Plant:
    """One member against a spring: length from the PWM, force from the length."""

    def __init__(self):
        self.length = REST_LENGTH
        self.pwm = 0.0

    def step(self, dt):
        self.length += self.pwm * FREE_SPEED * dt

    def raw_load(self):
        force = SPRING * max(0.0, self.length - REST_LENGTH)
        return TARE + int(force / NEWTONS_PER_COUNT)


class MemoryFile:
    """The module's flash: its settings file, kept across the reboot."""

    def __init__(self, values):
        self.values = values

    def load(self):
        return dict(self.values)

    def save(self, values):
        self.values = dict(values)


class Serial:
    """The master's USB serial port: bytes from the host in, bytes to the host out."""

    def __init__(self):
        self.incoming = bytearray()
        self.written = bytearray()

    def read(self):
        data = bytes(self.incoming)
        self.incoming = bytearray()
        return data

    def write(self, data):
        self.written.extend(data)


class Hardware:
    """The stand-in hardware (vttfw.fake_hw), built before the baseline: each board its own
    pins and radio, the member's load cell and pulse counter on the plant; the air between
    the radios is a list the rig hands over."""

    def __init__(self):
        self.plant = plant = Plant()
        self.air = []
        self.member_machine = FakeMachine(
            encoder=lambda: int((plant.length - REST_LENGTH) / METRES_PER_COUNT)
        )
        self.chip = HX711Chip(self.member_machine, 34, 32, source=plant.raw_load)
        self.member_radio = FakeRadio(MODULE_MAC, self.transmit)
        self.master_machine = FakeMachine()
        self.master_radio = FakeRadio(MASTER_MAC, self.transmit)

    def transmit(self, sender, to, frame):
        """ESP-NOW: every frame sent is in the air until the rig hands it over."""
        self.air.append((sender, frame))
        return True


class Rig:
    """Master, member, plant and host on one millisecond clock."""

    def __init__(self, heap, hardware):
        self.heap = heap
        from vttfw.hw import Clock, MasterBoard, MemberBoard
        from vttfw.master import MasterFirmware
        from vttfw.member import MemberFirmware
        from vttmod import protocol as p
        from vttmod import serial_link as s
        from vttmod.modes import MODE_FORCE, MODE_HOLD, MODE_LENGTH
        from vttmod.module import ModuleConfig

        self.p, self.s = p, s
        self.modes = (MODE_HOLD, MODE_FORCE, MODE_LENGTH)
        self.Clock, self.MemberBoard, self.MemberFirmware = Clock, MemberBoard, MemberFirmware
        self.t = 0
        self.plant = hardware.plant
        self.air = hardware.air
        self.member_machine, self.member_radio = hardware.member_machine, hardware.member_radio
        self.master_machine, self.master_radio = hardware.master_machine, hardware.master_radio
        config = ModuleConfig(tare_offset=TARE, length_offset=REST_LENGTH, stuck_samples=0)
        self.flash = MemoryFile(
            {"role": "member", "robot_id": ROBOT, "member": "m0", "module": config.to_dict()}
        )
        self.MasterBoard, self.MasterFirmware = MasterBoard, MasterFirmware
        self.host = p.HostLink(KEY, ROBOT, b"epoch-01")
        self.host_decoder = s.SerialDecoder()
        self.nonces = 0
        self.boots = 0
        self.master_boots = 0
        self.welcomes = 0
        self.states = 0
        self.commands = 0
        self.forces = []
        self.boot_master()
        self.boot()

    def boot_master(self):
        """Power the master on (again); the host hands it the peers and the armed stop."""
        self.serial = Serial()
        del self.master_radio.inbox[:]
        self.master_board = self.MasterBoard(
            machine=self.master_machine,
            espnow=self.master_radio.espnow,
            network=self.master_radio.network,
            clock=self.Clock(self.now),
            serial=self.serial,
        )
        self.master_machine.Pin(0).level = 1  # stop button released
        self.master = None
        self.master = self.MasterFirmware(self.master_board)
        self.master_boots += 1
        self.to_master(self.s.encode_peers([MODULE_MAC]))
        self.to_master(self.s.encode_arm_stop(self.host.stop(self.p.STOP_HOST_FAILSAFE)))

    def now(self):
        return self.t

    def random(self, n):
        self.nonces += 1
        return bytes([(self.nonces * 37 + i) & 0xFF for i in range(n)])

    def boot(self):
        """Power the member on (again): a new program over the same flash."""
        del self.member_radio.inbox[:]
        board = self.MemberBoard(
            machine=self.member_machine,
            espnow=self.member_radio.espnow,
            network=self.member_radio.network,
            clock=self.Clock(self.now),
            random=self.random,
        )
        board.config_file = self.flash
        self.member_board = board
        self.member = None  # the old program is garbage before the new one starts
        self.member = self.MemberFirmware(board, KEY)
        self.boots += 1

    def to_master(self, payload):
        self.serial.incoming.extend(self.s.encode_serial_frame(payload))

    def radio(self, frame, mac=None):
        self.to_master(self.s.encode_radio_tx(MODULE_MAC if mac is None else mac, frame))

    def host_step(self, command):
        p, s = self.p, self.s
        written = bytes(self.serial.written)
        self.serial.written = bytearray()
        for payload in self.host_decoder.feed(written):
            message = s.decode_serial_message(payload)
            if message is None or message[0] != s.SER_RADIO_RX:
                continue
            opened = self.host.open(message[1][2])
            if opened is None:
                continue
            if opened[0] == p.MSG_HELLO:
                mac, _version, _boots, nonce = opened[3]
                self.radio(self.host.welcome(mac, SLOT, nonce, self.random(p.NONCE_SIZE)))
                self.welcomes += 1
            elif opened[0] == p.MSG_STATE:
                self.states += 1
                self.forces.append(opened[3][1])
                del self.forces[:-10]
        if command is not None:
            self.radio(self.host.command([(SLOT,) + command]), s.BROADCAST_MAC)
            self.commands += 1

    def hand_over(self, receiver):
        for sender, frame in self.air:
            receiver.deliver(sender, frame)
        del self.air[:]

    def millisecond(self, command):
        """One millisecond of everything: master, member, plant, and the host's period."""
        self.t += 1
        self.master.poll()
        self.hand_over(self.member_radio)
        self.member.poll()
        self.hand_over(self.master_radio)
        motor = self.member_board.motor
        sign = 1.0 if motor.direction.value() else -1.0
        self.plant.pwm = sign * motor.pwm.duty_u16() / 65535.0
        self.plant.step(0.001)
        if self.t % HOST_PERIOD_MS == 0:
            self.host_step(command)

    def tick(self, phase, command):
        """A member tick (10 ms); a generator: yields once, after the heap sample."""
        self.heap.note_live(phase)
        for _ in range(10):
            self.millisecond(command)
        self.heap.sample(phase)
        yield

    def join(self, phase):
        for _ in range(300):
            yield from self.tick(phase, None)
            if self.member.link.joined and self.states:
                return
        raise AssertionError("the member did not join in 3 s")

    def control(self, phase, duration_ms):
        """Length control out to 1.01 m, a force ramp to 15 N and back, the module
        messages between (gains, tare, zero, fault reset), then hold."""
        p = self.p
        hold, force_mode, length_mode = self.modes
        start = self.t
        while self.t - start < duration_ms:
            seconds = (self.t - start) / 1000.0
            if seconds < 10.0:
                command = (length_mode, 1.01, 0.0)
            elif seconds < 40.0:
                force = min(15.0, 1.0 * (seconds - 10.0))
                command = (force_mode, force, 0.0)
            elif seconds < 55.0:
                command = (force_mode, max(0.0, 15.0 - (seconds - 40.0)), 0.0)
            else:
                command = (hold, 0.0, 0.0)
            if self.t - start == 41000:
                self.radio(self.host.seal(p.MSG_GAINS, p.encode_gains(SLOT, 0, 0.01, 0.02, 1.0)))
            if self.t - start == 56000:
                self.radio(self.host.seal(p.MSG_TARE, p.encode_tare(SLOT)))
                self.radio(self.host.seal(p.MSG_ZERO_LENGTH, p.encode_zero_length(SLOT, 1.2)))
                self.radio(self.host.seal(p.MSG_RESET_FAULTS, p.encode_reset_faults(SLOT, 0xFF)))
            yield from self.tick(phase, command)


def test_firmware_heap():
    hardware = Hardware()
    gc.collect()
    yield
    heap = Heap(gc.mem_alloc())
    import vttfw.hw  # noqa: F401  (what a board imports: vttfw.main's imports)
    import vttfw.master  # noqa: F401
    import vttfw.member  # noqa: F401

    heap.sample("import")
    yield
    rig = Rig(heap, hardware)
    heap.sample("boot")
    yield
    yield from rig.join("join")
    states_before = rig.states
    yield from rig.control("control", CONTROL_MS)
    states_in_control = rig.states - states_before
    lengths = [rig.member.module.length]
    rig.boot()
    heap.sample("reboot")
    yield
    yield from rig.join("reboot")
    yield from rig.control("after_reboot", AFTER_REBOOT_MS)
    lengths.append(rig.member.module.length)
    rig.boot_master()
    heap.sample("master_reboot")
    yield
    states_before = rig.states
    yield from rig.control("after_master_reboot", AFTER_REBOOT_MS)
    states_after_master_reboot = rig.states - states_before
    print("heap: baseline", heap.baseline)
    for phase in PHASES:
        print("heap:", phase, heap.peaks[phase], heap.live.get(phase, -1))
    print("rig: samples", heap.samples)
    print("rig: boots", rig.boots)
    print("rig: master_boots", rig.master_boots)
    print("rig: states_after_master_reboot", states_after_master_reboot)
    print("rig: welcomes", rig.welcomes)
    print("rig: states_in_control", states_in_control)
    print("rig: commands", rig.commands)
    print("rig: boot_count", rig.flash.values.get("boot_count"))
    print("rig: implementation", sys.implementation.name, sys.implementation._mpy & 0xFF)
    print("rig: module_files", ",".join(sorted(m for m in sys.modules if m.startswith("vtt"))))
    print(
        "rig: mpy_loaded",
        int(
            all(
                ".mpy" in str(getattr(sys.modules[m], "__file__", ""))
                for m in sys.modules
                if m.startswith("vtt")
            )
        ),
    )
    print("rig: length_after_zero", lengths[0])
    print("rig: length_after_reboot", lengths[1])
