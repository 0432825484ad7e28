"""Fuzzing of the whole radio link: generated frames through the serial framing, the
master, the radio, the member firmware and the host bridge, checked against invariants.

Not a speed benchmark: it measures robustness. Each generated input is one frame,
host -> module (a serial RADIO_TX payload into the master, relayed over the radio to a
joined member module) or module -> host (a radio frame into the master, or a serial
RADIO_RX payload straight into the bridge). Inputs are valid frames of every message
type (set points anywhere in the float range, sequence numbers anywhere), and
mutations of them: bit flips, byte changes, truncations, extensions, random bytes,
header fields changed and re-signed (valid HMAC), bodies replaced and re-signed,
replays, another key; the serial frame around them mutated too, with the CRC
recomputed (valid CRC) or not.

A crash is any of:

- an exception escaping a decoder, the master, the member firmware or the bridge
  (the firmware and the bridge count what they catch: any count is a crash, except
  the firmware's handler refusals of verified values, its documented rejection);
- a radio frame accepted whose tag does not verify under the standard library's HMAC
  with the robot key and the right binding, or that is not newer than the last
  accepted from its sender (stops and welcomes excepted, as the protocol says);
- a serial frame accepted whose CRC the standard library (``binascii.crc_hqx``)
  refuses;
- the module's state (mode, set points, configuration, link state) changed by a
  frame its link refused;
- a valid, fresh frame refused (a decoder that refuses everything is not robust);
- the motor still running after a valid stop, or after an exception was caught;
- a master peer outside the host's table.

Per stage (framing, CRC, HMAC, decode, firmware) the table gives how many inputs
reached it and how many passed, counted inside the code under test, so that a
catch-all rejecting everything early cannot pass for robustness. Every input that
crashes is saved to ``tests/fuzz_corpus/`` (one JSON file each, named by its hash);
``tests/test_fuzz_corpus.py`` replays them all.

    PYTHONPATH=src python benchmarks/fuzz_protocol.py [--frames 1000000] [--seed N] [--json]
"""

from __future__ import annotations

import argparse
import binascii
import hashlib
import hmac
import json
import math
import os
import random
import struct
import sys
import time
from pathlib import Path

from vtt.backends.bridge import HardwareBackend
from vtt.backends.robot import Robot, RobotModule
from vtt.core.signals import MemberCommand
from vttfw.master import MasterFirmware
from vttfw.member import MemberFirmware
from vttmod import auth
from vttmod import protocol as p
from vttmod import serial_link as s
from vttmod.modes import MODE_FORCE, MODE_HOLD, MODE_LENGTH, MODE_PWM

KEY = hashlib.sha256(b"vtt fuzz key").digest()
ROBOT_ID = 7
MODULE_MAC = bytes.fromhex("240ac4000001")
MASTER_MAC = bytes.fromhex("240ac40000aa")
CORPUS = Path(__file__).resolve().parents[1] / "tests" / "fuzz_corpus"
STAGES = ("framing", "crc", "hmac", "decode", "firmware")
CHECK_EVERY = 1000  # inputs between checks that a valid stop stops the motor
WINDOW = 200  # inputs kept with a crash in the corpus
EXTREMES = (0.0, -0.0, 1.0, -1.0, 0.5, 1e-45, 3.4e38, 3.5e38, 1e39, -1e39, 1e308, -1e308,
            math.inf, -math.inf, math.nan, 10**400, 2**31, -(2**63))  # fmt: skip


# --- stand-in hardware: one member module and the master on a shared radio ------------


class Air:
    """The radio: frames sent to a MAC (or broadcast) wait in the receivers' inboxes."""

    def __init__(self) -> None:
        self.inboxes: dict[bytes, list[tuple[bytes, bytes]]] = {}


class Radio:
    def __init__(self, air: Air, mac: bytes) -> None:
        self.air, self.mac = air, mac
        air.inboxes[mac] = []
        self.peers: list[bytes] = []

    def send(self, mac: bytes, frame: bytes) -> bool:
        for to, inbox in self.air.inboxes.items():
            if to != self.mac and (mac == s.BROADCAST_MAC or mac == to):
                inbox.append((self.mac, bytes(frame)))
        return True

    def recv(self) -> tuple[bytes, bytes] | None:
        inbox = self.air.inboxes[self.mac]
        return inbox.pop(0) if inbox else None

    def set_peers(self, macs: list[bytes]) -> None:
        self.peers = [bytes(m) for m in macs]

    def rssi(self, mac: bytes) -> int:
        return -40


class Motor:
    pwm = 0.0

    def set(self, pwm: float) -> None:
        self.pwm = pwm if -1.0 <= pwm <= 1.0 else 0.0


class Memory:
    def __init__(self, values: dict) -> None:
        self.values = values

    def load(self) -> dict:
        return dict(self.values)

    def save(self, values: dict) -> None:
        self.values = dict(values)


class Clock:
    """One millisecond clock for every part; the bridge waits by running the robot."""

    def __init__(self) -> None:
        self.ms = 0
        self.robot: Chain | None = None

    def now(self) -> float:
        return self.ms / 1000.0

    def wait_until(self, deadline: float, host: HardwareBackend) -> None:
        while self.ms < deadline * 1000.0:
            self.ms += 1
            assert self.robot is not None
            self.robot.step(host)


class MemberBoard:
    def __init__(self, air: Air, clock: Clock) -> None:
        self.clock = clock
        self.radio = Radio(air, MODULE_MAC)
        self.mac = MODULE_MAC
        self.motor = Motor()
        self.load_cell = self  # a reading that moves a little: not a stuck sensor
        self._reading = 0
        self.counter = type("Counter", (), {"value": lambda _self: 0})()
        self.config_file = Memory({"role": "member", "robot_id": ROBOT_ID})
        self._nonces = 0

    def now_ms(self) -> int:
        return self.clock.ms

    def read(self) -> int:
        self._reading = (self._reading + 1) % 3
        return self._reading

    def random(self, n: int) -> bytes:
        self._nonces += 1
        return hashlib.sha256(b"nonce %d" % self._nonces).digest()[:n]


class Port:
    """The host's end of the serial line: bytes both ways, no loss."""

    def __init__(self) -> None:
        self.to_master = bytearray()
        self.to_host = bytearray()

    @property
    def in_waiting(self) -> int:
        return len(self.to_host)

    def read(self, n: int) -> bytes:
        data = bytes(self.to_host[:n])
        del self.to_host[:n]
        return data

    def write(self, data: bytes) -> None:
        self.to_master.extend(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


class MasterBoard:
    def __init__(self, air: Air, clock: Clock, port: Port) -> None:
        self.clock, self.port = clock, port
        self.radio = Radio(air, MASTER_MAC)
        self.serial = self

    def now_ms(self) -> int:
        return self.clock.ms

    def read(self) -> bytes:
        data = bytes(self.port.to_master)
        self.port.to_master.clear()
        return data

    def write(self, data: bytes) -> None:
        self.port.to_host.extend(data)

    def stop_pressed(self) -> bool:
        return False


class Chain:
    """The bridge, the master and one member module, joined."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.clock.robot = self
        self.air = Air()
        self.port = Port()
        self.member_board = MemberBoard(self.air, self.clock)
        self.firmware = MemberFirmware(self.member_board, KEY)
        self.master = MasterFirmware(MasterBoard(self.air, self.clock, self.port))
        robot = Robot(ROBOT_ID, (RobotModule(MODULE_MAC, "m0"),))
        self.bridge = HardwareBackend(
            robot, self.port, KEY, clock=self.clock, discovery_timeout=2.0, state_timeout=1e9,
            nonces=random.Random(ROBOT_ID).randbytes,  # the same robot every run
        )  # fmt: skip

    def step(self, host: HardwareBackend | None = None) -> None:
        """One millisecond of the robot (the master, then the module), then the host reads."""
        self.master.poll()
        self.firmware.poll()
        (host or self.bridge).pump()


# --- counting what reaches each stage, inside the code under test ---------------------


class Stages:
    def __init__(self) -> None:
        self.reached = dict.fromkeys(STAGES, 0)
        self.passed = dict.fromkeys(STAGES, 0)
        self.accepted: list[bytes] = []  # radio frames a link accepted, for the checks

    def count(self, stage: str, ok: bool) -> None:
        self.reached[stage] += 1
        self.passed[stage] += bool(ok)


_cobs_decode = s.cobs_decode
_ORIGINALS = (
    (s.SerialDecoder, "_finish"),
    (auth.Signer, "verify"),
    (p, "decode_body"),
    (p.HostLink, "open"),
    (p.ModuleLink, "open"),
)


def instrument(stages: Stages) -> list:
    """Count, inside the code under test, what reaches and passes each stage; returns
    what :func:`uninstrument` needs to put the code back."""
    saved = [(owner, name, getattr(owner, name)) for owner, name in _ORIGINALS]
    finish, verify, decode_body, host_open, module_open = (item[2] for item in saved)
    tags = [0, 0]  # tags checked, tags that verified (a frame may be tried under several)

    def counted_finish(self, encoded):
        decoded = _cobs_decode(encoded)
        framed = decoded is not None and len(decoded) > 2
        stages.count("framing", framed)
        out = finish(self, encoded)
        if framed:
            stages.count("crc", out is not None)
        return out

    def counted_verify(self, message, tag, binding=b""):
        ok = verify(self, message, tag, binding)
        tags[0] += 1
        tags[1] += ok
        return ok

    def counted_decode(msg_type, body):
        out = decode_body(msg_type, body)
        stages.count("decode", out is not None)
        return out

    def counted_open(original):
        def open_(self, frame):
            decoded = stages.passed["decode"]
            tags[:] = [0, 0]
            out = original(self, frame)
            if tags[0]:
                stages.count("hmac", tags[1] > 0)
            if stages.passed["decode"] > decoded:  # its body decoded: replay, session checks
                stages.count("firmware", out is not None)
            if out is not None:
                stages.accepted.append(bytes(frame))
            return out

        return open_

    s.SerialDecoder._finish = counted_finish
    auth.Signer.verify, p.decode_body = counted_verify, counted_decode
    p.HostLink.open, p.ModuleLink.open = counted_open(host_open), counted_open(module_open)
    return saved


def uninstrument(saved: list) -> None:
    for owner, name, original in saved:
        setattr(owner, name, original)


# --- inputs -----------------------------------------------------------------------------


class Generator:
    def __init__(self, robot: Chain, rng: random.Random) -> None:
        self.robot, self.rng = robot, rng
        self.stranger = p.HostLink(b"not the robot's key", ROBOT_ID, b"strange!")
        self.recorded: dict[str, list[bytes]] = {"down": [], "up": []}  # for replays
        self.hellos = p.ModuleLink(KEY, ROBOT_ID, MODULE_MAC)  # a recorded module's hellos

    def number(self) -> object:
        rng = self.rng
        return rng.choice(EXTREMES) if rng.random() < 0.3 else rng.uniform(-2.0, 2.0)

    def host_body(self, msg_type: int) -> bytes:
        rng, n = self.rng, self.number
        slot = rng.choice((0, 0, 1, 19, p.ALL_SLOTS))
        if msg_type == p.MSG_COMMAND:
            modes = (MODE_HOLD, MODE_FORCE, MODE_LENGTH, MODE_PWM)
            slots = rng.sample(range(p.MAX_SLOTS), rng.randint(0, 4)) or [0]
            return p.encode_command([(i, rng.choice(modes), n(), n()) for i in slots])
        f = lambda: p.wire_float(n())  # noqa: E731 - the float32 fields
        bodies = {
            p.MSG_GAINS: lambda: p.encode_gains(slot, rng.randint(0, 1), f(), f(), f()),
            p.MSG_TARE: lambda: p.encode_tare(slot),
            p.MSG_ZERO_LENGTH: lambda: p.encode_zero_length(slot, f()),
            p.MSG_STOP: lambda: p.encode_stop(rng.randint(0, 2)),
            p.MSG_RESET_FAULTS: lambda: p.encode_reset_faults(slot, rng.randint(0, 255)),
            p.MSG_HEARTBEAT: lambda: p.encode_heartbeat(rng.getrandbits(32)),
            p.MSG_CONFIG: lambda: p.encode_config(
                slot, f(), f(), f(), f(), f(), f(), rng.randint(0, 65535)
            ),
            p.MSG_WELCOME: lambda: p.encode_welcome(
                rng.choice((MODULE_MAC, MASTER_MAC)), rng.randint(0, 19), rng.randbytes(8),
                self.robot.bridge.link.epoch_nonce, rng.randbytes(8),
            ),
        }  # fmt: skip
        return bodies[msg_type]()

    def module_frame(self) -> bytes:
        rng, link = self.rng, self.robot.firmware.link
        if rng.random() < 0.2:
            return self.hellos.hello(1, rng.getrandbits(32), rng.randbytes(8))
        if not link.joined or link.exhausted:
            return self.hellos.hello(1, 1, rng.randbytes(8))
        counts = rng.choice((0, 1, -1, 2**31 - 1, -(2**31)))
        return link.state(counts, p.wire_float(self.number()), rng.uniform(-1, 1),
                          rng.choice((MODE_HOLD, MODE_FORCE)), rng.getrandbits(16),
                          rng.getrandbits(32))  # fmt: skip

    def mutate(
        self, frame: bytes, signer: auth.Signer, binding: bytes, direction: str
    ) -> tuple[bytes, str]:
        """A mutation of a radio frame and its name; "valid" leaves it alone."""
        rng = self.rng
        recorded = self.recorded[direction]
        self.recorded[direction] = (recorded + [frame])[-64:]
        kind = rng.choice(MUTATIONS)
        data = bytearray(frame)
        if kind == "valid":
            return frame, kind
        if kind == "flip":
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif kind == "byte":
            data[rng.randrange(len(data))] = rng.randrange(256)
        elif kind == "truncate":
            del data[rng.randrange(len(data)) :]
        elif kind == "extend":
            data.extend(rng.randbytes(rng.randint(1, 40)))
        elif kind == "random":
            data = bytearray(rng.randbytes(rng.randint(0, 300)))
            if data and rng.random() < 0.5:
                data[0] = p.VERSION_BYTE
        elif kind in ("header", "body"):  # changed, then signed again: a valid tag
            # (not the sequence number: a key holder may jump it, and the link then
            # refuses the sender's real frames, as it must)
            message = data[: -auth.TAG_SIZE]
            if kind == "header" and len(message) >= p.HEADER_SIZE:
                message[rng.randint(1, 3)] = rng.randrange(256)
            else:
                message[p.HEADER_SIZE :] = rng.randbytes(rng.randint(0, p.MAX_BODY))
            data = message + signer.tag(bytes(message), binding)
        elif kind == "replay" and recorded:
            data = bytearray(rng.choice(recorded))
        elif kind == "key":
            message = data[: -auth.TAG_SIZE]
            data = message + auth.Signer(rng.randbytes(32)).tag(bytes(message), binding)
        return bytes(data), kind

    def serial(self, payload: bytes) -> tuple[bytes, str]:
        """Serial bytes carrying ``payload``, mutated or not."""
        rng = self.rng
        kind = rng.choice(SERIAL_MUTATIONS)
        if kind == "valid":
            return framed(payload), kind
        if kind == "payload":  # changed, CRC recomputed: a valid CRC
            data = bytearray(payload)
            data[rng.randrange(len(data))] = rng.randrange(256)
            if rng.random() < 0.3:
                del data[rng.randrange(len(data)) :]
            return framed(bytes(data) or b"\x00"), kind
        encoded = bytearray(framed(payload))
        i = rng.randrange(1, len(encoded) - 1)
        if kind == "flip":
            encoded[i] ^= 1 << rng.randrange(8)
        elif kind == "drop":
            del encoded[i]
        elif kind == "zero":
            encoded.insert(i, 0)
        elif kind == "garbage":
            encoded = bytearray(rng.randbytes(rng.randint(1, 600))) + encoded
        return bytes(encoded), kind


def framed(payload: bytes) -> bytes:
    """The serial frame of ``payload``, even one longer than a valid frame may be."""
    crc = struct.pack("<H", binascii.crc_hqx(payload, 0xFFFF))
    return b"\x00" + s.cobs_encode(payload + crc) + b"\x00"


MUTATIONS = ("valid", "valid", "flip", "byte", "truncate", "extend", "random", "header",
             "body", "body", "replay", "key")  # fmt: skip
SERIAL_MUTATIONS = ("valid", "valid", "valid", "payload", "flip", "drop", "zero", "garbage")


# --- the run ------------------------------------------------------------------------------


def module_snapshot(firmware: MemberFirmware) -> tuple:
    module, link = firmware.module, firmware.link
    loop = module.loop
    return (module.mode, repr(loop.__dict__), repr(module.config.to_dict()), module.faults,
            link.host_guard.last, link.session_nonce, link.slot, link.host_nonce)  # fmt: skip


def tag_ok(frame: bytes, binding: bytes) -> bool:
    mac = hmac.new(KEY, frame[: -auth.TAG_SIZE] + binding, hashlib.sha256).digest()
    return hmac.compare_digest(mac[: auth.TAG_SIZE], frame[-auth.TAG_SIZE :])


class Fuzzer:
    """A chain with its code instrumented until :meth:`close` (a context manager)."""

    def __init__(self, seed: int, save: bool = True) -> None:
        self.stages = Stages()
        self._saved = instrument(self.stages)
        self.robot = Chain()
        self.seed, self.save = seed, save
        self.window: list[dict] = []
        self.rng = random.Random(seed)
        self.gen = Generator(self.robot, self.rng)
        self.inputs = 0
        self.crashes: list[dict] = []
        # Newest sequence number accepted per session (the harness's own record): the
        # module's of the host's frames, the host's per module session nonce.
        self.newest: dict[bytes, int] = {}

    def close(self) -> None:
        uninstrument(self._saved)

    def __enter__(self) -> Fuzzer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # One input each way.

    def down(self, radio: bytes | None = None, serial: bytes | None = None) -> None:
        """Host -> module: serial bytes into the master, relayed to the module."""
        robot, gen = self.robot, self.gen
        host = robot.bridge.link
        if serial is None:
            if radio is None:
                msg_type = self.rng.choice(p.HOST_MESSAGES)
                frame = host.seal(msg_type, gen.host_body(msg_type))
                binding = b"" if msg_type in p.UNBOUND_MESSAGES else host.epoch_nonce
                radio, _ = gen.mutate(frame, host.signer, binding, "down")
            mac = self.rng.choice((MODULE_MAC, s.BROADCAST_MAC))
            payload = bytes([s.SER_RADIO_TX]) + mac + b"\x01" + radio  # any length
            serial, _ = gen.serial(payload)
        self.window.append({"direction": "down", "serial": serial.hex()})
        inbox = robot.air.inboxes[MODULE_MAC]
        robot.master.poll()  # what the bridge wrote before, first
        good = robot.master.decoder.good
        robot.port.to_master.extend(serial)
        robot.master.poll()
        if robot.master.decoder.good > good:
            self._check_crc(serial, "down", radio)
        firmware = robot.firmware
        while inbox:
            sender, frame = inbox.pop(0)
            before = module_snapshot(firmware)
            self.stages.accepted.clear()
            firmware.receive(sender, frame, robot.clock.ms)
            if self.stages.accepted:
                self._check_accepted_by_module(frame, serial)
            elif module_snapshot(firmware) != before:
                self._crash("a refused frame changed the module", serial, "down")

    def up(
        self, radio: bytes | None = None, serial: bytes | None = None, mac: bytes = MODULE_MAC
    ) -> None:
        """Module -> host: through the master's radio (from ``mac``: a stranger may send
        from any), or as serial bytes into the bridge."""
        robot, gen = self.robot, self.gen
        bridge = robot.bridge
        if serial is None and radio is None:
            frame = gen.module_frame()
            link = robot.firmware.link
            binding = b"" if p.parse_header(frame)[0] == p.MSG_HELLO else link.session_nonce
            radio, _ = gen.mutate(frame, link.signer, binding or b"", "up")
            if self.rng.random() < 0.5:  # else through the master's radio
                payload = bytes([s.SER_RADIO_RX]) + MODULE_MAC + b"\xd8" + radio
                serial, _ = gen.serial(payload)
            elif self.rng.random() < 0.1:
                mac = self.rng.randbytes(6)
        self.window.append(
            {"direction": "up", "serial": serial.hex()}
            if serial is not None
            else {"direction": "up", "radio": bytes(radio or b"").hex(), "mac": mac.hex()}
        )
        bridge.pump()  # what the master wrote before, first
        errors = bridge.errors
        if serial is None:
            robot.air.inboxes[MASTER_MAC].append((mac, radio))
            robot.master.poll()
        else:
            robot.port.to_host.extend(serial)
        sessions = {slot: session[0] for slot, session in bridge.link.sessions.items()}
        offers = [o[3] for slot_offers in bridge.link.offers.values() for o in slot_offers]
        self.stages.accepted.clear()
        bridge.pump()
        if bridge.errors > errors:
            self._crash("the bridge caught an exception", serial or radio, "up")
        for frame in self.stages.accepted:
            header = p.parse_header(frame)
            if header[0] == p.MSG_HELLO:
                if not tag_ok(frame, b""):
                    self._crash("the host accepted a hello with a bad tag", serial or radio, "up")
                continue
            bindings = [b for b in [sessions.get(header[2])] + offers if b is not None]
            binding = next((b for b in bindings if tag_ok(frame, b)), None)
            if binding is None:
                self._crash("the host accepted a frame with a bad tag", serial or radio, "up")
            elif header[3] <= self.newest.get(binding, -1):
                self._crash("the host accepted a stale frame", serial or radio, "up")
            else:
                self.newest[binding] = header[3]

    # Invariants.

    def _check_crc(self, serial: bytes, direction: str, radio: bytes | None) -> None:
        for chunk in serial.split(b"\x00"):
            decoded = _cobs_decode(chunk) if chunk else None
            if decoded is not None and len(decoded) > 2:
                crc = binascii.crc_hqx(decoded[:-2], 0xFFFF)
                if struct.unpack("<H", decoded[-2:])[0] == crc:
                    return
        self._crash("a serial frame with a bad CRC was accepted", serial, direction)

    def _check_accepted_by_module(self, frame: bytes, serial: bytes) -> None:
        firmware = self.robot.firmware
        msg_type, _robot, _sender, seq = p.parse_header(frame)
        binding = b"" if msg_type in p.UNBOUND_MESSAGES else firmware.link.host_nonce or b""
        if not tag_ok(frame, binding):
            self._crash("the module accepted a frame with a bad tag", serial, "down")
        elif msg_type == p.MSG_WELCOME:
            self.newest[b"module"] = seq  # the session starts after the welcome
        elif msg_type != p.MSG_STOP:
            if seq <= self.newest.get(b"module", -1):
                self._crash("the module accepted a stale frame", serial, "down")
            self.newest[b"module"] = seq

    def check(self) -> None:
        """The checks of a checkpoint; the window of inputs starts again."""
        self.check_motor()
        self.valid_frames_get_through()
        self.window.clear()

    def check_motor(self) -> None:
        """A valid stop through the whole chain stops the motor at the next tick."""
        robot = self.robot
        robot.bridge.stop()
        for _ in range(robot.firmware.period_ms + 1):
            robot.clock.ms += 1
            robot.step()
        if robot.member_board.motor.pwm != 0.0:
            self._crash("the motor runs after a valid stop", b"", "down")
        if robot.firmware.faults or robot.master.faults:
            self._crash(f"an exception was caught: {robot.firmware.last_fault!r}", b"", "down")
        peers = set(robot.master.board.radio.peers) - set(robot.master.peer_table)
        if peers:  # the serial line is the host's: what comes over it may make peers
            self._crash("the master has peers the host did not give it", b"", "down")
        if not robot.firmware.link.joined:  # rejoin if a mutated welcome or the watchdog...
            for _ in range(600):
                robot.clock.ms += 1
                robot.step()

    def valid_frames_get_through(self) -> None:
        """Completeness: a fresh valid command is taken, a fresh state is read."""
        robot = self.robot
        robot.bridge.write({"m0": MemberCommand.pwm_mode(0.1)})
        seq = robot.bridge.link.seq
        states = robot.bridge._members["m0"].states
        for _ in range(robot.firmware.period_ms * 3):
            robot.clock.ms += 1
            robot.step()
        if robot.firmware.link.joined and robot.firmware.link.host_guard.last < seq:
            self._crash("a valid command was refused", b"", "down")
        if robot.firmware.link.joined and robot.bridge._members["m0"].states == states:
            self._crash("valid states were refused", b"", "up")

    def _crash(self, reason: str, data: bytes, direction: str) -> None:
        """Record a crash; the corpus gets the inputs since the last check (the failing
        one last) and the seed and count that reproduce the whole run."""
        entry = {"reason": reason, "seed": self.seed, "inputs": self.inputs + 1,
                 "window": self.window[-WINDOW:]}  # fmt: skip
        self.crashes.append(entry)
        if self.save:
            CORPUS.mkdir(parents=True, exist_ok=True)
            name = hashlib.sha256(json.dumps(entry, sort_keys=True).encode()).hexdigest()[:16]
            (CORPUS / f"{name}.json").write_text(json.dumps(entry, indent=1) + "\n")

    def run(self, frames: int, progress: bool) -> None:
        start = time.perf_counter()
        for i in range(frames):
            try:
                (self.down if i % 2 == 0 else self.up)()
            except Exception as exc:  # noqa: BLE001 - that is what a crash is
                self._crash(f"exception {exc!r}", b"", "down" if i % 2 == 0 else "up")
            self.inputs += 1
            if i % 10 == 9:  # time passes: the module ticks
                self.robot.clock.ms += 1
                self.robot.step()
            if i % CHECK_EVERY == CHECK_EVERY - 1:
                self.check()
                if progress and i % (50 * CHECK_EVERY) == 50 * CHECK_EVERY - 1:
                    rate = (i + 1) / (time.perf_counter() - start)
                    print(f"  {i + 1} inputs, {len(self.crashes)} crashes, {rate:.0f}/s",
                          file=sys.stderr)  # fmt: skip


def replay(entry: dict, rerun_limit: int = 20_000) -> list[dict]:
    """The crashes a corpus entry still causes (none once fixed): its window of inputs
    through a fresh chain, then, if short enough, the seeded run that found it."""
    with Fuzzer(entry["seed"], save=False) as fuzzer:
        for item in entry["window"]:
            step = fuzzer.down if item["direction"] == "down" else fuzzer.up
            if "serial" in item:
                step(serial=bytes.fromhex(item["serial"]))
            else:
                fuzzer.up(radio=bytes.fromhex(item["radio"]), mac=bytes.fromhex(item["mac"]))
            fuzzer.inputs += 1
        # Safety only: the window's valid frames, replayed into another run, may make the
        # links refuse the real ones later (a key holder's jump in sequence numbers).
        fuzzer.check_motor()
        crashes = fuzzer.crashes
    if entry["inputs"] <= rerun_limit:
        with Fuzzer(entry["seed"], save=False) as rerun:
            rerun.run(-(-entry["inputs"] // CHECK_EVERY) * CHECK_EVERY, progress=False)
            crashes += rerun.crashes
    return crashes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="inputs to generate")
    parser.add_argument("--seed", type=int, default=None, help="default: a fresh one")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), "little")
    start = time.perf_counter()
    with Fuzzer(seed) as fuzzer:
        fuzzer.run(args.frames, progress=not args.json)
    elapsed = time.perf_counter() - start
    result = {
        "seed": seed,
        "inputs": fuzzer.inputs,
        "seconds": elapsed,
        "crashes": len(fuzzer.crashes),
        "reasons": sorted({c["reason"] for c in fuzzer.crashes}),
        "stages": {k: [fuzzer.stages.reached[k], fuzzer.stages.passed[k]] for k in STAGES},
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"fuzz_protocol: {fuzzer.inputs} inputs in {elapsed:.0f} s (seed {seed})")
    print(f"{'stage':<10} {'reached':>10} {'passed':>10}")
    for stage in STAGES:
        print(f"{stage:<10} {fuzzer.stages.reached[stage]:>10} {fuzzer.stages.passed[stage]:>10}")
    print(f"crashes: {len(fuzzer.crashes)}" + "".join(f"\n  {r}" for r in result["reasons"]))
    if fuzzer.crashes:
        print(f"saved to {CORPUS}")
        sys.exit(1)


if __name__ == "__main__":
    main()
