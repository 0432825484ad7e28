"""Faults of the whole radio chain on the emulator (bridge -> master -> modules -> twin):
a master reset, replayed hellos while a module joins, the host's sequence numbers running
out, and set points the modules must refuse, answered as the simulator answers them."""

import math

import pytest

from vtt.backends.emulator import EmulatorBackend
from vtt.signals import MemberCommand
from vtt.sim.backend import SimBackend, SimParams
from vtt.sim.link import LinkParams
from vtt.sim.scene import Scene
from vtt.truss.library import configuration
from vttmod import protocol as p
from vttmod.modes import MODE_LENGTH, STATUS_REJECTED

TRUSS = configuration("tetrahedron")
PERIOD = 0.02
FREE = "m03"
NO_LOSS = SimParams(link=LinkParams(loss_probability=0.0))


def drive(backend, commands, duration):
    for _ in range(round(duration / PERIOD)):
        backend.write(commands)
        backend.advance(PERIOD)


def true_pwm(backend, member):
    return backend.emulator._module(member).electronics.pwm


def test_a_reset_master_gets_its_peer_table_and_armed_stop_again_and_stops_a_silent_host():
    params = SimParams(link=LinkParams(loss_probability=0.0), module={"watchdog_periods": 1000})
    with EmulatorBackend(Scene(TRUSS), params, state_timeout=0.5) as backend:
        emulator = backend.emulator
        setups = backend.bridge.master_setups
        emulator.reset_master()
        assert emulator.master.stop_frame is None and emulator.master.peer_table == []
        drive(backend, {FREE: MemberCommand.pwm_mode(0.3)}, 0.2)
        assert backend.bridge.master_setups == setups + 1
        assert emulator.master.stop_frame is not None
        assert emulator.master.peer_table == [m.mac for m in emulator.robot.modules]
        assert true_pwm(backend, FREE) > 0.29
        # The host goes silent with long module watchdogs: only the master's stop helps.
        drive(backend, {FREE: MemberCommand.pwm_mode(0.3)}, 0.1)
        emulator.run_until(backend.time + 0.4)
        assert true_pwm(backend, FREE) == 0.0 and emulator.master.stops_sent >= 1


def hellos_of(frames, mac):
    return [f for sender, f in frames if sender == mac and p.parse_header(f)[0] == p.MSG_HELLO]


def test_hellos_replayed_while_a_module_joins_do_not_cut_it_off():
    with EmulatorBackend(Scene(TRUSS), NO_LOSS, state_timeout=0.5) as backend:
        emulator = backend.emulator
        mac = emulator._module(FREE).mac
        captured = []
        send = emulator._radio_send

        def record(sender, to, frame):
            captured.append((sender, frame))
            return send(sender, to, frame)

        emulator._radio_send = record
        for _ in range(p.MAX_OFFERS + 2):  # a stranger records the hellos of several boots
            emulator.reboot(FREE)
            drive(backend, {}, 0.3)
        recorded = hellos_of(captured, mac)
        assert len(set(recorded)) >= p.MAX_OFFERS + 2
        emulator.reboot(FREE)
        for _ in range(15):  # and replays them all, every period, while it joins again
            emulator.master_air.inbox.extend((mac, frame) for frame in recorded)
            backend.advance(PERIOD)
        drive(backend, {FREE: MemberCommand.length_mode(backend.read().modules[FREE].length)}, 0.5)
        state = backend.read().modules[FREE]  # fresh states: no ModuleTimeout
        assert state.mode == MODE_LENGTH


def test_the_host_running_out_of_sequence_numbers_starts_a_new_epoch_and_the_modules_rejoin():
    with EmulatorBackend(Scene(TRUSS), NO_LOSS, state_timeout=0.5) as backend:
        bridge = backend.bridge
        bridge.link.seq = p.MAX_SEQ - 5
        hold = {name: MemberCommand.hold() for name in backend.member_names}
        for _ in range(round(2.0 / PERIOD)):  # write never raises; reads may wait for the rejoin
            bridge.write(hold)
            bridge.advance(PERIOD)
        assert bridge.link.epochs == 2 and bridge.link.seq < 10**4
        welcomes = bridge.link_statistics()["members"]
        assert all(welcomes[name]["welcomes"] == 2 for name in backend.member_names)
        length = backend.read().modules[FREE].length
        drive(backend, {FREE: MemberCommand.length_mode(length)}, 0.2)
        assert backend.read().modules[FREE].mode == MODE_LENGTH


BAD_COMMANDS = {
    "force beyond float32": MemberCommand.force_mode(1e39),
    "length beyond float32": MemberCommand.length_mode(-1e300),
    "pwm beyond float32": MemberCommand.pwm_mode(3e38 * 10),
    "rate beyond float32": MemberCommand.force_mode(1.0, rate=1e308),
    "integer of 400 digits": MemberCommand(MODE_LENGTH, length=10**400),
    "not a number": MemberCommand(MODE_LENGTH, length="1.0"),  # type: ignore[arg-type]
    "nan": MemberCommand.length_mode(math.nan),
}


@pytest.mark.parametrize("backend_type", ["sim", "emulator"])
def test_set_points_out_of_range_get_the_same_answer_on_every_backend(backend_type):
    make = SimBackend if backend_type == "sim" else EmulatorBackend
    with make(Scene(TRUSS), NO_LOSS) as backend:
        length = backend.read().modules[FREE].length
        good = MemberCommand.length_mode(length)
        others = {name: MemberCommand.hold() for name in backend.member_names if name != FREE}
        answers = {}
        for what, bad in BAD_COMMANDS.items():
            drive(backend, {FREE: good, **others}, 0.06)
            backend.write({FREE: bad, **others})  # raises nothing
            backend.advance(0.04)
            states = backend.read().modules
            answers[what] = bool(states[FREE].status & STATUS_REJECTED)
            assert not any(states[n].status & STATUS_REJECTED for n in others), what
            drive(backend, {name: MemberCommand.hold() for name in others}, 0.04)  # others only
            assert not any(backend.read().modules[n].status & STATUS_REJECTED for n in others)
        assert answers == {what: True for what in BAD_COMMANDS}
