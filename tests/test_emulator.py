"""The whole chain on a simulated clock: bridge -> pty -> master -> radio -> module firmware
-> digital twin; fault cases, and a paper experiment against the direct simulation."""

import math

import numpy as np
import pytest

from vtt.backends.bridge import HardwareBackend
from vtt.backends.emulator import Emulator, EmulatorBackend, EmulatorClock, Faults
from vtt.control.config import ControllerConfig
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.runner import run
from vtt.core.signals import MemberCommand, ModuleSettings
from vtt.core.supervisor import Supervisor
from vtt.errors import ModuleTimeout, UnsupportedSettingError
from vtt.sim.backend import SimBackend, SimParams, module_overrides
from vtt.sim.link import LinkParams
from vtt.sim.scene import ExternalLoadCell, Scene
from vtt.truss.library import configuration
from vttfw.member import FRAMES_PER_POLL, HELLO_PERIOD_MS
from vttmod import protocol as p
from vttmod.hardware import ESPNOW_PHY_RATES, RADIO_PHY
from vttmod.modes import (
    MODE_HOLD,
    MODE_LENGTH,
    STATUS_OVERFORCE,
    STATUS_REJECTED,
    STATUS_SENSOR,
    STATUS_WATCHDOG,
)

TRUSS = configuration("tetrahedron")
CONTROL_PERIOD = 0.02
FREE = "m03"  # to the free node n3


def emulator(module=None, link=None, seed=0, **options):
    params = SimParams(link=LinkParams() if link is None else link, module=module or {})
    return EmulatorBackend(Scene(TRUSS), params, seed=seed, **options)


def drive(backend, commands, duration):
    for _ in range(round(duration / CONTROL_PERIOD)):
        backend.write(commands)
        backend.advance(CONTROL_PERIOD)


def true_pwm(backend, member):
    return backend.emulator._module(member).electronics.pwm


def test_every_module_joins_and_reports_its_calibrated_length():
    with emulator() as backend:
        states = backend.read().modules
        truth = backend.record()["true_member_lengths"]
        for i, name in enumerate(backend.member_names):
            assert abs(states[name].length - truth[i]) < 2e-3, name
            assert states[name].mode == MODE_HOLD


class LateBoot(EmulatorClock):
    """The emulator's clock, with module ``member`` switched on at ``at`` [s] only."""

    def __init__(self, emulator, member, at):
        super().__init__(emulator)
        self.member, self.at = member, at
        emulator.power(member, False)

    def wait_until(self, deadline, host):
        if deadline >= self.at and not self.emulator._module(self.member).powered:
            self.emulator.run_until(self.at, host)
            self.emulator.power(self.member, True)
        super().wait_until(deadline, host)


@pytest.mark.parametrize("start", ["radio_out_at_start", "one_module_late"])
def test_the_run_starts_without_a_watchdog_whenever_the_modules_joined(start):
    """A module's watchdog trips 0.2 s after its boot without a command: on every module
    when the host hears none for 0.4 s (out of range, switched on after them), and on
    those that joined first while the host waits for a late one (one switched on 0.2 s
    after them, or whose first hello was lost: its repeat comes 0.2 s later). The host
    holds them from their join on and starts the run once each has taken a command."""
    robot = Emulator(Scene(TRUSS), SimParams(link=LinkParams()), seed=0)
    try:
        clock = EmulatorClock(robot)
        if start == "radio_out_at_start":
            robot.link_loss(0.4)
            joins = 0.4
        else:  # as if its first hello were lost: it joins with the repeat
            joins = HELLO_PERIOD_MS / 1000
            clock = LateBoot(robot, FREE, joins)
        with HardwareBackend(robot.robot, robot.port, robot.key, clock=clock,
                             members=robot.plant.member_names) as bridge:  # fmt: skip
            observation = bridge.read()
            assert robot.time > joins
            assert not any(s.status & STATUS_WATCHDOG for s in observation.modules.values())
            assert all(s.mode == MODE_HOLD for s in observation.modules.values())
            assert Supervisor(TRUSS).check(0.0, observation, None) == []
    finally:
        robot.close()


def test_every_board_sends_at_the_robots_phy_rate_and_the_twin_models_that_rate():
    with emulator() as backend:
        code = ESPNOW_PHY_RATES[RADIO_PHY]
        assert backend.emulator.master_air.phy_rate == code
        assert all(module.air.phy_rate == code for module in backend.emulator.modules)
    assert LinkParams().phy == RADIO_PHY
    assert SimBackend(Scene(TRUSS)).params.link.phy == RADIO_PHY


def test_the_emulated_robot_loads_the_channel_as_the_twin_does():
    """The firmware's frames (12 modules' states, the master's command frame) on the
    emulator's channel: the twin's frames and busy time, and no collisions beyond chance
    (the emulator's modules poll in lockstep, the robot's at their own phases)."""
    scene = Scene(configuration("double_tetrahedron"))
    stats = []
    for make in (EmulatorBackend, SimBackend):
        with make(scene, SimParams(link=LinkParams()), seed=3) as backend:
            channel = (
                backend.emulator._down.channel_statistics
                if isinstance(backend, EmulatorBackend)
                else backend.channel_statistics
            )
            before = channel()
            drive(backend, {name: MemberCommand.hold() for name in backend.member_names}, 1.0)
            after = channel()
            stats.append(
                (after.transmissions - before.transmissions,
                 after.collisions - before.collisions, after.busy - before.busy)
            )  # fmt: skip
    (frames, collisions, busy), (twin_frames, _, twin_busy) = stats
    assert frames == twin_frames == 50 * 13  # 12 states and a command frame every 20 ms
    assert busy == pytest.approx(twin_busy, rel=0.01)
    assert collisions <= 0.01 * frames


def test_module_holds_within_three_control_periods_when_commands_stop():
    # 3 control periods of 20 ms are 6 module ticks of 10 ms: watchdog_periods = 6. The
    # last command, written at t0, reaches the module at its tick t0 + 10 ms; the sixth
    # tick without a command, at t0 + 60 ms, holds.
    with emulator(module={"watchdog_periods": 6}, link=LinkParams(loss_probability=0.0)) as b:
        drive(b, {FREE: MemberCommand.pwm_mode(0.4)}, 0.2)  # ends 20 ms after its last write
        b.advance(0.03)  # t0 + 50 ms: the tick at t0 + 40 ms still drives
        assert true_pwm(b, FREE) == pytest.approx(0.4, abs=1e-4)
        b.advance(0.02)  # t0 + 70 ms: the tick at t0 + 60 ms held
        assert true_pwm(b, FREE) == 0.0
        b.advance(0.04)
        assert b.read().modules[FREE].status & STATUS_WATCHDOG


def test_nan_and_out_of_range_set_points_are_rejected_and_the_last_valid_kept():
    with emulator(link=LinkParams(loss_probability=0.0)) as backend:
        start = backend.read().modules[FREE].length
        target = start + 0.01
        drive(backend, {FREE: MemberCommand.length_mode(target)}, 0.5)
        for bad in (math.nan, math.inf, 10.0):
            # Shorter than the 20-tick watchdog: rejected commands do not feed it.
            drive(backend, {FREE: MemberCommand.length_mode(bad)}, 0.1)
            state = backend.read().modules[FREE]
            assert state.status & STATUS_REJECTED and state.mode == MODE_LENGTH
            firmware = backend.emulator.module_firmware(FREE)
            assert firmware.module.loop.length_setpoint == pytest.approx(target, abs=1e-6)
            drive(backend, {FREE: MemberCommand.length_mode(target)}, 0.1)
        drive(backend, {FREE: MemberCommand.length_mode(target)}, 1.5)
        assert backend.read().modules[FREE].length == pytest.approx(target, abs=1e-3)


def test_over_force_stops_the_motor_and_latches_until_reset():
    with emulator(module={"force_limit": 60.0}, link=LinkParams(loss_probability=0.0)) as b:
        drive(b, {FREE: MemberCommand.pwm_mode(0.2)}, 0.2)
        b.emulator.add_load(FREE, 80.0)  # someone leans on the member
        drive(b, {FREE: MemberCommand.pwm_mode(0.2)}, 0.1)
        assert b.read().modules[FREE].status & STATUS_OVERFORCE and true_pwm(b, FREE) == 0.0
        b.emulator.add_load(FREE, 0.0)  # gone again: the fault stays latched
        drive(b, {FREE: MemberCommand.pwm_mode(0.2)}, 0.5)
        assert b.read().modules[FREE].status & STATUS_OVERFORCE and true_pwm(b, FREE) == 0.0
        b.reset_faults((FREE,))
        drive(b, {FREE: MemberCommand.pwm_mode(0.2)}, 0.1)
        assert not b.read().modules[FREE].status & STATUS_OVERFORCE
        assert true_pwm(b, FREE) == pytest.approx(0.2, abs=1e-4)


def test_rebooted_module_rejoins_and_starts_from_its_measured_length_with_no_jump():
    with emulator(link=LinkParams(loss_probability=0.0)) as backend:
        start = backend.read().modules[FREE].length
        drive(backend, {FREE: MemberCommand.length_mode(start + 0.02)}, 2.0)
        drive(backend, {FREE: MemberCommand.hold()}, 1.0)  # comes to rest: config stored
        before = backend.read().modules[FREE].length
        backend.emulator.reboot(FREE)
        drive(backend, {FREE: MemberCommand.hold()}, 0.5)
        after = backend.read().modules[FREE]
        assert backend.link_statistics().members[FREE].sessions == 2
        assert backend.emulator.module_firmware(FREE).settings["boot_count"] == 2
        assert after.length == pytest.approx(before, abs=2e-4)  # about one count
        truth = backend.record()["true_member_lengths"][backend.member_names.index(FREE)]
        assert after.length == pytest.approx(truth, abs=2e-3)
        drive(backend, {FREE: MemberCommand.length_mode(before)}, 0.5)  # commands resume
        assert backend.read().modules[FREE].mode == MODE_LENGTH
        assert backend.read().modules[FREE].length == pytest.approx(before, abs=1e-3)


def test_replayed_and_duplicated_frames_have_no_effect():
    link = LinkParams(loss_probability=0.0, duplicate_probability=0.5, preserve_order=False)
    with emulator(link=link) as backend:
        captured = []
        emulator_ = backend.emulator
        send = emulator_._radio_send

        def record(sender, to, frame):
            captured.append((sender, frame))
            return send(sender, to, frame)

        emulator_._radio_send = record
        start = backend.read().modules[FREE].length
        drive(backend, {FREE: MemberCommand.length_mode(start + 0.01)}, 0.2)
        old = list(captured)
        drive(backend, {FREE: MemberCommand.length_mode(start + 0.005)}, 1.0)
        firmware = emulator_.module_firmware(FREE)
        rejected = firmware.link.rejected
        module_air = emulator_._module(FREE).air
        module_air.inbox.extend(old)  # an attacker replays the first commands
        backend.advance(CONTROL_PERIOD * (len(old) // FRAMES_PER_POLL + 1))  # a period each
        assert firmware.link.rejected >= rejected + len(old)
        assert firmware.module.loop.length_setpoint == pytest.approx(start + 0.005, abs=1e-6)
        assert backend.bridge.link.rejected > 0  # the host dropped the duplicated states


def test_stuck_and_saturated_load_cells_are_latched_sensor_faults():
    with emulator(link=LinkParams(loss_probability=0.0)) as backend:
        backend.emulator.set_load_cell(FREE, "saturated")
        backend.emulator.set_load_cell("m13", "stuck")
        drive(backend, {"m13": MemberCommand.pwm_mode(0.2), FREE: MemberCommand.hold()}, 2.5)
        states = backend.read().modules
        assert states[FREE].status & STATUS_SENSOR and math.isnan(states[FREE].force)
        assert states["m13"].status & STATUS_SENSOR  # identical raw for 200 driven ticks
        assert true_pwm(backend, "m13") == 0.0
        assert not states["m23"].status & STATUS_SENSOR


def test_a_module_without_power_times_out_naming_it_and_what_to_check():
    with emulator(link=LinkParams(loss_probability=0.0)) as backend:
        backend.emulator.power(FREE, False)
        drive(backend, {}, 0.4)
        with pytest.raises(ModuleTimeout, match=r"no state from module m03 .* is it powered\?"):
            backend.read()


def test_stop_reaches_every_module_through_a_lossy_link():
    with emulator(link=LinkParams(loss_probability=0.3), seed=4) as backend:
        drive(backend, {name: MemberCommand.pwm_mode(0.2) for name in ("m03", "m13", "m23")}, 0.3)
        backend.stop()
        backend.advance(CONTROL_PERIOD)
        assert all(true_pwm(backend, name) == 0.0 for name in backend.member_names)


def test_master_stops_the_robot_when_the_host_goes_silent():
    with emulator(module={"watchdog_periods": 1000}, link=LinkParams(loss_probability=0.0)) as b:
        drive(b, {FREE: MemberCommand.pwm_mode(0.3)}, 0.2)
        b.emulator.run_until(b.time + 0.2)  # the host says nothing
        assert true_pwm(b, FREE) > 0.29
        b.emulator.run_until(b.time + 0.1)
        assert true_pwm(b, FREE) == 0.0
        assert b.emulator.master.stops_sent >= 1


def test_the_chain_survives_loss_reordering_corruption_and_serial_noise():
    link = LinkParams(loss_probability=0.1, preserve_order=False, jitter_mean=3e-3)
    faults = Faults(radio_corruption=0.05, serial_corruption=0.05)
    with emulator(link=link, faults=faults, seed=2, state_timeout=0.5) as backend:
        start = backend.read().modules[FREE].length
        drive(backend, {FREE: MemberCommand.length_mode(start + 0.01)}, 2.0)
        assert backend.read().modules[FREE].length == pytest.approx(start + 0.01, abs=2e-3)
        stats = backend.link_statistics()
        counters = stats.counters
        assert counters["serial.bad_crc"] > 0 and counters["rejected_frames"] > 0
        assert 0.05 < stats.members[FREE].state_loss < 0.3
        assert counters["errors"] == 0
        assert counters["master.serial_good"] > 0


def node_force_step(backend):
    """The paper's node-force experiment on the tetrahedron: 10 N/s to 30 N in x at n3."""
    p3 = TRUSS.positions[TRUSS.node_index("n3")]

    def reference(t):
        return Reference({"n3": p3}, forces={"n3": np.array([min(10.0 * t, 30.0), 0.0, 0.0])})

    controller = make_controller("paper", TRUSS, ControllerConfig(("n3",)))
    with backend:
        recording = run(controller, backend, reference, 5.0, CONTROL_PERIOD)
    return recording["load_cell_cell"][:, 0]


def test_tetrahedron_node_force_step_through_the_emulator_matches_the_direct_simulation():
    scene = Scene(TRUSS, load_cells=(ExternalLoadCell("cell", "n3"),))
    direct = node_force_step(SimBackend(scene, seed=0))
    other_seed = node_force_step(SimBackend(scene, seed=1))
    emulated = node_force_step(EmulatorBackend(scene, seed=0))
    assert len(emulated) == len(direct)

    def rms(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))

    # "Within noise": the emulated run differs from the direct one by no more than two
    # direct runs with different sensor and radio noise differ from each other (plus
    # 0.5 N: the emulator quantises PWM to 16 bits and delays states by up to one
    # module period more), and it holds the paper's 5 % of the set point.
    noise = rms(direct, other_seed)
    assert rms(emulated, direct) <= 2.0 * noise + 0.5, (rms(emulated, direct), noise)
    hold = emulated[-50:].mean()
    assert abs(hold - 30.0) < 0.05 * 30.0


def test_settings_before_the_run_are_deployed_to_flash_and_gains_later_go_by_radio():
    with emulator() as backend:
        backend.configure(ModuleSettings(dead_zone_compensation=True, force_kp=0.03))
        breakaway = backend.emulator.params.plant.actuator.breakaway_pwm
        for member in backend.member_names:
            config = backend.emulator.module_firmware(member).module.config
            assert config.dead_zone_pwm == breakaway and config.force_kp == 0.03
        drive(backend, {FREE: MemberCommand.hold()}, 0.1)
        backend.configure(ModuleSettings(force_ki=0.005))
        drive(backend, {FREE: MemberCommand.hold()}, 0.1)
        ki = backend.emulator.module_firmware(FREE).module.config.force_ki
        assert ki == pytest.approx(0.005, rel=1e-6)  # float32 on the wire
        with pytest.raises(UnsupportedSettingError, match="'dead_zone_compensation' cannot"):
            backend.configure(ModuleSettings(dead_zone_compensation=False))


def test_settings_before_the_run_reach_the_flash_without_a_second_discovery():
    with emulator(link=LinkParams(loss_probability=0.0)) as backend:
        emu, bridge = backend.emulator, backend.bridge
        boots = [m.firmware.settings["boot_count"] for m in emu.modules]
        sent = bridge.bytes_written
        backend.configure(ModuleSettings(dead_zone_compensation=True, force_kp=0.03))
        # the same robot and the same bridge: nothing powered up, nothing discovered again
        assert backend.emulator is emu and backend.bridge is bridge
        assert bridge.master_setups == 1 and bridge.bytes_written == sent
        assert [m.firmware.settings["boot_count"] for m in emu.modules] == boots
        breakaway = emu.params.plant.actuator.breakaway_pwm
        for module in emu.modules:
            stored = module.flash.load()["module"]
            assert stored["dead_zone_pwm"] == breakaway and stored["force_kp"] == 0.03
        emu.reboot(FREE)  # the settings are in the flash: a reboot comes back with them
        config = emu.module_firmware(FREE).module.config
        assert config.dead_zone_pwm == breakaway and config.force_kp == 0.03


def test_a_run_with_settings_deployed_before_it_is_the_run_of_a_robot_flashed_with_them():
    # Deployed in place after power-up, or in the flash from power-on (params.module): the
    # modules were holding still while the robot was discovered, so the runs are the same.
    scene = Scene(TRUSS, load_cells=(ExternalLoadCell("cell", "n3"),))
    settings = ModuleSettings(dead_zone_compensation=True, force_kp=0.03)
    deployed = EmulatorBackend(scene, seed=0)
    deployed.configure(settings)
    # the values a deploy of these settings writes: the break-away PWM and the drive's
    # load term of the twin's actuator, the gain
    values = module_overrides(settings, deployed.emulator.params.plant.actuator)
    assert values["force_kp"] == 0.03 and values["drive_load_pwm"] > 0.0
    flashed = EmulatorBackend(scene, SimParams(module=values), seed=0)
    a, b = node_force_step(deployed), node_force_step(flashed)
    without = node_force_step(EmulatorBackend(scene, seed=0))
    assert np.abs(a - b).max() <= 1e-9 < np.abs(a - without).max()


# Link faults: a master reset, replayed hellos, exhaustion, set points modules refuse.


def test_a_reset_master_gets_its_peer_table_and_armed_stop_again_and_stops_a_silent_host():
    with emulator(
        module={"watchdog_periods": 1000}, link=LinkParams(loss_probability=0.0), state_timeout=0.5
    ) as backend:
        emu = backend.emulator
        setups = backend.bridge.master_setups
        emu.reset_master()
        assert emu.master.stop_frame is None and emu.master.peer_table == []
        drive(backend, {FREE: MemberCommand.pwm_mode(0.3)}, 0.2)
        assert backend.bridge.master_setups == setups + 1
        assert emu.master.stop_frame is not None
        assert emu.master.peer_table == [m.mac for m in emu.robot.modules]
        assert true_pwm(backend, FREE) > 0.29
        # The host goes silent with long module watchdogs: only the master's stop helps.
        drive(backend, {FREE: MemberCommand.pwm_mode(0.3)}, 0.1)
        emu.run_until(backend.time + 0.4)
        assert true_pwm(backend, FREE) == 0.0 and emu.master.stops_sent >= 1


def hellos_of(frames, mac):
    return [f for sender, f in frames if sender == mac and p.parse_header(f)[0] == p.MSG_HELLO]


def test_hellos_replayed_while_a_module_joins_do_not_cut_it_off():
    with emulator(link=LinkParams(loss_probability=0.0), state_timeout=0.5) as backend:
        emu = backend.emulator
        mac = emu._module(FREE).mac
        captured = []
        send = emu._radio_send

        def record(sender, to, frame):
            captured.append((sender, frame))
            return send(sender, to, frame)

        emu._radio_send = record
        for _ in range(p.MAX_OFFERS + 2):  # a stranger records the hellos of several boots
            emu.reboot(FREE)
            drive(backend, {}, 0.3)
        recorded = hellos_of(captured, mac)
        assert len(set(recorded)) >= p.MAX_OFFERS + 2
        emu.reboot(FREE)
        for _ in range(15):  # and replays them all, every period, while it joins again
            emu.master_air.inbox.extend((mac, frame) for frame in recorded)
            backend.advance(CONTROL_PERIOD)
        drive(backend, {FREE: MemberCommand.length_mode(backend.read().modules[FREE].length)}, 0.5)
        state = backend.read().modules[FREE]  # fresh states: no ModuleTimeout
        assert state.mode == MODE_LENGTH
        # every replayed hello was answered, yet only the boots opened sessions
        assert backend.link_statistics().members[FREE].sessions == 1 + p.MAX_OFFERS + 3
        assert backend.bridge._members[FREE].hellos > 15 * len(recorded)


def test_the_host_running_out_of_sequence_numbers_starts_a_new_epoch_and_the_modules_rejoin():
    with emulator(link=LinkParams(loss_probability=0.0), state_timeout=0.5) as backend:
        bridge = backend.bridge
        bridge.link.seq = p.MAX_SEQ - 5
        hold = {name: MemberCommand.hold() for name in backend.member_names}
        for _ in range(round(2.0 / CONTROL_PERIOD)):  # write never raises
            bridge.write(hold)
            bridge.advance(CONTROL_PERIOD)
        assert bridge.link.epochs == 2 and bridge.link.seq < 10**4
        members = bridge.link_statistics().members
        assert all(members[name].sessions == 2 for name in backend.member_names)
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
    with make(Scene(TRUSS), SimParams(link=LinkParams(loss_probability=0.0))) as backend:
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
