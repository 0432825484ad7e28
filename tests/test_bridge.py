"""The host bridge and the firmware against hostile input (Hypothesis): random bytes,
truncated and corrupted frames, wrong keys, replays, oversize frames. Nothing raises,
nothing hangs, nothing acts, and the next good frame gets through."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vtt.backends.emulator import EmulatorBackend
from vtt.core.signals import MemberCommand, ModuleSettings
from vtt.errors import BackendError, UnsupportedSettingError
from vtt.sim.backend import SimParams
from vtt.sim.link import LinkParams
from vtt.sim.scene import Scene
from vtt.truss.library import configuration
from vttmod import protocol as p
from vttmod import serial_link as s
from vttmod.modes import MODE_LENGTH

FUZZ = settings(  # derandomised: the same examples on every CI run (the fuzzer explores)
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
TRUSS = configuration("tetrahedron")
FREE = "m03"


@pytest.fixture(scope="module")
def backend():
    params = SimParams(link=LinkParams(loss_probability=0.0))
    with EmulatorBackend(Scene(TRUSS), params, seed=0, state_timeout=1.0) as b:
        yield b


def radio_frames():
    """Frames a stranger can make: random, truncated, bit-flipped, wrong key, oversize."""
    stranger = p.HostLink(b"a key that is not the robot's", 1, b"strange!")
    module = p.ModuleLink(b"a key that is not the robot's", 1, bytes([2, 0, 0, 0, 0, 4]))
    good = [stranger.command([(i, MODE_LENGTH, 2.0, 0.0)]) for i in range(6)] + [
        module.hello(1, 1, b"12345678")
    ]
    base = st.sampled_from(good)
    return st.one_of(
        st.binary(max_size=300),
        base,
        st.tuples(base, st.integers(0, 40)).map(lambda t: t[0][: t[1]]),
        st.tuples(base, st.integers(0, 200), st.integers(0, 7)).map(
            lambda t: (
                t[0][: t[1] % len(t[0])]
                + bytes([t[0][t[1] % len(t[0])] ^ (1 << t[2])])
                + t[0][t[1] % len(t[0]) + 1 :]
            )
        ),
    )


def serial_chunks():
    """What can come up the serial line: noise, and radio frames wrapped well or badly."""
    wrapped = radio_frames().map(
        lambda f: (
            s.encode_serial_frame(s.encode_radio_rx(bytes([2, 0, 0, 0, 0, 1]), -40, f))
            if 0 < len(f) <= p.MAX_FRAME
            else b"\x00" + bytes(f).replace(b"\x00", b"\x01")
        )
    )
    oversize = st.binary(min_size=300, max_size=700).map(lambda b: b.replace(b"\x00", b"\x07"))
    return st.lists(st.one_of(st.binary(max_size=80), wrapped, oversize), max_size=6)


@FUZZ
@given(chunks=serial_chunks())
def test_bridge_never_raises_or_acts_on_garbage_and_reads_the_next_good_state(backend, chunks):
    written = backend.bridge.bytes_written
    for chunk in chunks:
        backend.emulator.inject_serial(bytes(chunk))
    backend.emulator._hand_over(backend.bridge)  # the bridge reads it all, raising nothing
    assert backend.bridge.bytes_written == written  # sent nothing in answer
    assert backend.bridge.errors == 0
    before = backend.read().modules[FREE].time
    backend.write({name: MemberCommand.hold() for name in backend.member_names})
    backend.advance(0.04)
    assert backend.read().modules[FREE].time > before  # resynchronised: fresh states


@FUZZ
@given(frames=st.lists(radio_frames(), max_size=8))
def test_module_firmware_never_raises_or_acts_on_forged_or_broken_frames(backend, frames):
    emulator = backend.emulator
    firmware = emulator.module_firmware(FREE)
    setpoint = firmware.module.loop.length_setpoint
    mode = firmware.module.mode
    air = emulator._module(FREE).air
    for frame in frames:
        air.inbox.append((b"\x02\x00\x00\x00\x00\x00", bytes(frame)))
    backend.write({name: MemberCommand.hold() for name in backend.member_names})
    backend.advance(0.02)
    assert firmware.errors == 0
    assert firmware.module.loop.length_setpoint == setpoint
    assert firmware.module.mode == mode
    assert firmware.link.joined


@FUZZ
@given(chunks=serial_chunks())
def test_master_firmware_never_raises_or_sends_on_serial_garbage(backend, chunks):
    master = backend.emulator.master
    sent = master.counters["radio_tx_ok"] + master.counters["radio_tx_failed"]
    for chunk in chunks:
        backend.emulator.serial.buffer.extend(chunk)
    master.poll()
    assert master.counters["radio_tx_ok"] + master.counters["radio_tx_failed"] == sent


def test_commands_for_unknown_members_and_unsendable_settings_are_refused(backend):
    with pytest.raises(BackendError, match=r"unknown members \['m99'\]; members: \['m01'"):
        backend.write({"m99": MemberCommand.hold()})
    with pytest.raises(UnsupportedSettingError, match="'dead_zone_compensation' cannot be"):
        backend.bridge.configure(ModuleSettings(dead_zone_compensation=True))


def test_gains_sent_by_the_bridge_reach_every_module(backend):
    backend.bridge.configure(ModuleSettings(force_kp=0.02, force_ki=0.004))
    backend.advance(0.04)
    for member in backend.member_names:
        loop = backend.emulator.module_firmware(member).module.loop
        assert loop.force_kp == pytest.approx(0.02) and loop.force_ki == pytest.approx(0.004)


def test_a_missing_port_is_a_backend_error_saying_what_to_check():
    from vtt.backends.bridge import HardwareBackend
    from vtt.backends.emulator import Emulator

    emulator = Emulator(Scene(TRUSS))
    emulator.close()
    with pytest.raises(BackendError, match="is the master plugged in"):
        HardwareBackend(emulator.robot, "/dev/does-not-exist", b"k" * 32)
