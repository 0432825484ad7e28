"""The digital twin's per-period work in one compiled call per control tick.

One call of :func:`twin_advance` runs a whole control tick (or any number of
module periods): radio deliveries to the modules, every module's logic
(:func:`vttmod.module.module_tick`, the firmware's own source), the state reports
and their radio link, the actuators (with the drive's load-dependent friction),
the spherical joints' friction before every physics step, MuJoCo's ``mj_step``
and the sensors, with the injected faults of
:class:`FaultArrays` where the real ones act. :func:`plant_period` is the plant's
part alone (for the emulator, which runs the real firmware between periods).

Everything here is a plain function over arrays, compiled with numba by
:func:`vtt.compile.compiled`, and runnable interpreted
(``NUMBA_DISABLE_JIT=1``), which is its readable reference. The random draws
are made in Python, ahead, from the same generators in the same order as one
draw per event would be (the sensors' noise, the radio's draws), so a run is
the same whichever way it executes. Later physics (friction laws, radio
contention, ground contact) belongs inside these functions.

``mj_step`` is called from inside: bound by name to MuJoCo's own library
(llvmlite's ``add_symbol`` and an external function declaration, which numba
can cache; a ctypes call could not be cached). This bypasses the Python
bindings' error handler: MuJoCo's warnings still land in ``data.warning``,
which the caller checks after every call (:class:`vtt.sim.stability.DivergenceMonitor`).
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import Any, NamedTuple

import mujoco
import numba
import numpy as np
from llvmlite import binding
from numba import types
from numba.experimental import structref

from vtt.compile import FastCall
from vtt.errors import SimulationError
from vtt.sim.actuator import member_extension_rate
from vtt.sim.friction import joint_friction_apply
from vtt.sim.link import (
    DRAW_BACKOFF,
    DRAW_HANDOVER,
    LinkDraws,
    LinkState,
    channel_advance,
    channel_due,
    links_deliver,
    links_due,
    links_send,
)
from vtt.sim.sensors import load_cell_settle, load_cells_update, tooth_counts
from vtt.sim.stability import StateView, looks_healthy
from vtt.truss.statics import member_end_force
from vttmod.modes import MODE_FORCE, MODE_HOLD, MODE_LENGTH, MODE_PWM
from vttmod.module import REPORT_FIELDS, module_command, module_report, module_restart, module_tick


def _libmujoco() -> ctypes.CDLL:
    """MuJoCo's shared library, the one the Python bindings loaded."""
    folder = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))
    found += sorted(glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    found += sorted(glob.glob(os.path.join(folder, "mujoco.dll")))
    if not found:
        raise ImportError(f"MuJoCo's shared library is not in {folder}")
    return ctypes.CDLL(found[0])


_LIBMUJOCO = _libmujoco()

mj_step: Any
if numba.config.DISABLE_JIT:  # type: ignore[attr-defined]  # numba sets its config at run time

    def mj_step(model: int, data: int) -> None:
        """``mj_step`` of the model and data at these addresses (interpreted runs)."""
        _LIBMUJOCO.mj_step(ctypes.c_void_p(model), ctypes.c_void_p(data))

else:
    binding.add_symbol("mj_step", ctypes.cast(_LIBMUJOCO.mj_step, ctypes.c_void_p).value)
    # void mj_step(const mjModel*, mjData*); the pointers are passed as addresses.
    mj_step = types.ExternalFunction("mj_step", types.void(types.uintp, types.uintp))

# Indices of PlantArrays.constants.
C_STALL_FORCE = 0  # [N]
C_FREE_SPEED = 1  # [m/s]
C_BREAKAWAY_PWM = 2  # [PWM], nominal (each member's own: PlantArrays.breakaway)
C_DRIVE_FRICTION = 3  # the drive's friction per newton of member force [1]
C_MODULE_PERIOD = 4  # [s]
C_PHYSICS_STEPS = 5  # MuJoCo steps per module period
C_CELL_PERIOD = 6  # [s]
C_CELL_NOISE_STD = 7  # [N]
C_CELL_SCALE = 8  # [counts/N]
C_LENGTH_PER_COUNT = 9  # [m]
C_INITIAL_COUNT = 10  # [counts]
C_JOINT_ARM = 11  # the spherical joints' friction torque per newton of member force [m]
C_SLIP_SPEED = 12  # the joints' friction smoothing speed [m/s]
C_TIMESTEP = 13  # the physics step [s]
C_COUNTS_BAND_FEED = 14  # 1: the tooth counters count the rest lengths (the band fed)
CONSTANTS = 15


class PlantArrays(NamedTuple):
    """Everything :func:`plant_period` reads and writes, one entry per member (M,) unless said.

    The MuJoCo arrays are views of the model's and data's own memory.

    Attributes:
        ctrl, actuator_force, ten_length, xpos, qvel, qfrc_applied: MuJoCo's (views).
        actuators, tendons: Each member's actuator and tendon id.
        member_nodes: Each member's two nodes, (M, 2).
        node_bodies, node_dofs, node_inverse_mass: Each node's body, its degree of
            freedom along each world axis (-1: held), (N, 3), and 1 / its mass [1/kg].
        node_positions, node_velocities, joint_forces, member_forces_now: The joints'
            friction's scratch (:func:`vtt.sim.friction.joint_friction_apply`).
        pwm: Held motor command [PWM].
        breakaway: Each member's drive break-away PWM [PWM] (the modules' spread).
        forces, lengths: Member forces [N] and lengths [m] at the last sensing.
        l_min, l_max: Length limits [m].
        clock: Plant time [s], (1,).
        cell_offset, cell_next, cell_time, cell_counts, cell_fresh, noise, noise_cursor:
            The load cells' (:class:`vtt.sim.sensors.LoadCell`).
        tooth_reference, tooth_fraction, tooth_counts: The tooth counters'.
        act, act_index: MuJoCo's actuator states (a view; the rest lengths [m]) and each
            member's index into it.
        counted: The lengths the tooth counters follow at the last sensing [m]: the rest
            lengths (``C_COUNTS_BAND_FEED``) or the member lengths.
        cell_body, far_body: The body of the node at each member's load cell, and of
            the node at its other end.
        cell_half_weight: Half of each member's weight [N] where its load cell sits at
            its end (``LoadCellParams.at_member_end``), else 0.
        cell_force: The axial force at each load cell [N]
            (:func:`vtt.truss.statics.member_end_force`).
        cell_history, cell_history_cursor, cell_settled: The load cells' settling filter
            (:func:`vtt.sim.sensors.load_cell_settle`) and its output [N].
        constants: The ``C_*`` values.
    """

    ctrl: np.ndarray
    actuator_force: np.ndarray
    ten_length: np.ndarray
    xpos: np.ndarray
    qvel: np.ndarray
    qfrc_applied: np.ndarray
    actuators: np.ndarray
    tendons: np.ndarray
    member_nodes: np.ndarray
    node_bodies: np.ndarray
    node_dofs: np.ndarray
    node_inverse_mass: np.ndarray
    node_positions: np.ndarray
    node_velocities: np.ndarray
    joint_forces: np.ndarray
    member_forces_now: np.ndarray
    pwm: np.ndarray
    breakaway: np.ndarray
    forces: np.ndarray
    lengths: np.ndarray
    l_min: np.ndarray
    l_max: np.ndarray
    clock: np.ndarray
    cell_offset: np.ndarray
    cell_next: np.ndarray
    cell_time: np.ndarray
    cell_counts: np.ndarray
    cell_fresh: np.ndarray
    noise: np.ndarray
    noise_cursor: np.ndarray
    tooth_reference: np.ndarray
    tooth_fraction: np.ndarray
    tooth_counts: np.ndarray
    act: np.ndarray
    act_index: np.ndarray
    counted: np.ndarray
    cell_body: np.ndarray
    far_body: np.ndarray
    cell_half_weight: np.ndarray
    cell_force: np.ndarray
    cell_history: np.ndarray
    cell_history_cursor: np.ndarray
    cell_settled: np.ndarray
    constants: np.ndarray


def plant_sense(plant: PlantArrays) -> None:
    """Member forces and lengths from MuJoCo, then the load cells (the force at their end
    of the member, through their settling filter) and the tooth counters (on the band
    fed, or on the member lengths)."""
    c = plant.constants
    band_feed = c[C_COUNTS_BAND_FEED] != 0.0
    for i in range(plant.forces.shape[0]):
        plant.forces[i] = plant.actuator_force[plant.actuators[i]]
        plant.lengths[i] = plant.ten_length[plant.tendons[i]]
        plant.counted[i] = plant.act[plant.act_index[i]] if band_feed else plant.lengths[i]
        rise = plant.xpos[plant.cell_body[i], 2] - plant.xpos[plant.far_body[i], 2]
        plant.cell_force[i] = member_end_force(
            plant.forces[i], plant.cell_half_weight[i], rise, plant.lengths[i]
        )
    load_cell_settle(
        plant.cell_force, plant.cell_history, plant.cell_history_cursor, plant.cell_settled
    )
    load_cells_update(
        plant.clock[0],
        plant.cell_settled,
        plant.cell_offset,
        plant.cell_next,
        plant.cell_time,
        plant.cell_counts,
        plant.cell_fresh,
        c[C_CELL_PERIOD],
        c[C_CELL_NOISE_STD],
        c[C_CELL_SCALE],
        plant.noise,
        plant.noise_cursor,
    )
    tooth_counts(
        plant.counted,
        plant.tooth_reference,
        plant.tooth_fraction,
        c[C_LENGTH_PER_COUNT],
        int(c[C_INITIAL_COUNT]),
        plant.tooth_counts,
    )


def plant_period(model: int, data: int, plant: PlantArrays) -> None:
    """One module period with the PWM held: actuator rates (with the drive's friction),
    then the period's physics steps, each after the joints' friction from that step's
    member forces and node velocities (:func:`vtt.sim.friction.joint_friction_apply`),
    then the sensors."""
    c = plant.constants
    for i in range(plant.pwm.shape[0]):
        plant.ctrl[plant.actuators[i]] = member_extension_rate(
            plant.pwm[i],
            plant.forces[i],
            plant.lengths[i],
            plant.l_min[i],
            plant.l_max[i],
            c[C_STALL_FORCE],
            c[C_FREE_SPEED],
            plant.breakaway[i],
            c[C_DRIVE_FRICTION],
        )
    arm = c[C_JOINT_ARM]
    for _ in range(int(c[C_PHYSICS_STEPS])):
        if arm != 0.0:
            joint_friction_apply(
                plant.xpos, plant.qvel, plant.qfrc_applied, plant.actuator_force,
                plant.actuators, plant.node_bodies, plant.node_dofs, plant.member_nodes,
                plant.node_inverse_mass, arm, c[C_SLIP_SPEED], c[C_TIMESTEP],
                plant.node_positions, plant.node_velocities, plant.member_forces_now,
                plant.joint_forces,
            )  # fmt: skip
        mj_step(model, data)
    plant.clock[0] += c[C_MODULE_PERIOD]
    plant_sense(plant)


class ModuleArrays(NamedTuple):
    """The simulated modules and what the host last received from them.

    Attributes:
        modules: Each module's flat state (vttmod.module's ``M_*``), (M, MODULE_SIZE).
        loops: Each module's loop state (vttmod.member_loop's ``L_*``), (M, LOOP_SIZE).
        host: The host's latest report of each module, vttmod.module.REPORT_FIELDS, (M, 6).
        host_changed: 1 where ``host`` changed since the flag was cleared, (M,).
        ticks: Module periods run so far, (1,).
    """

    modules: np.ndarray
    loops: np.ndarray
    host: np.ndarray
    host_changed: np.ndarray
    ticks: np.ndarray


#: Column of an up-link payload after the report's fields: the sender's boot count, its
#: link session (a rebooted module's reports, whose clock starts again, are new, not stale).
REPORT_SESSION = len(REPORT_FIELDS)

#: Floats in an up-link payload: the report (vttmod.module.REPORT_FIELDS) and its session.
UP_PAYLOAD_WIDTH = REPORT_SESSION + 1


class FaultArrays(NamedTuple):
    """Injected faults (:meth:`vtt.sim.backend.SimBackend.inject`), one entry per member
    (M,). They act where the real ones do: in the raw reading the module's electronics
    take, in the module's power, in its radio; the host sees them only in the reports.

    Attributes:
        cell_raw: The raw reading the module's HX711 gives instead of the load cell's
            [counts] (stuck: a frozen reading; saturated: the top code); NaN: healthy.
        powered: 1.0 where the module has power; 0.0 where it was cut: it neither
            ticks, nor hears, nor reports, and its motor gets PWM 0.
        reboot: 1.0 where the module restarts at its next period (the kernel clears it).
        boot_time: Plant time of each module's last boot [s]: its clock reads the
            plant's minus this.
        boot_counts: The tooth count at each module's last boot [counts]: its counter
            starts again from 0 there.
        boots: Each module's boots since the start (its link session, in its reports).
        host_boots: The session of the report of each module the host holds.
        link_down_until: Plant time [s] before which every frame sent to or from each
            module is lost (a burst of link loss; frames already in the air still
            arrive, as on the emulator); the radio's statistics count them as sent and
            lost.
    """

    cell_raw: np.ndarray
    powered: np.ndarray
    reboot: np.ndarray
    boot_time: np.ndarray
    boot_counts: np.ndarray
    boots: np.ndarray
    host_boots: np.ndarray
    link_down_until: np.ndarray


def no_faults(members: int) -> FaultArrays:
    """Fault inputs of ``members`` healthy modules, booted at time 0."""
    return FaultArrays(
        cell_raw=np.full(members, np.nan),
        powered=np.ones(members),
        reboot=np.zeros(members),
        boot_time=np.zeros(members),
        boot_counts=np.zeros(members, dtype=np.int64),
        boots=np.zeros(members),
        host_boots=np.zeros(members),
        link_down_until=np.full(members, -np.inf),
    )


def hears(faults: FaultArrays, i: int, now: float) -> bool:
    """True when module ``i``'s radio carries a frame sent to it straight at ``now`` [s]."""
    return faults.powered[i] != 0.0 and now >= faults.link_down_until[i]


def lost_in_burst(bank: LinkState, faults: FaultArrays, i: int, now: float) -> bool:
    """True, and counted on ``bank`` as a frame sent and lost, when a frame to or from
    module ``i`` sent at ``now`` [s] falls in a burst of link loss."""
    if now >= faults.link_down_until[i]:
        return False
    bank.sent[i] += 1
    bank.lost[i] += 1
    return True


def restart_due_modules(
    twin: ModuleArrays, faults: FaultArrays, now: float, counts: np.ndarray
) -> None:
    """The modules due to reboot start again at ``now`` [s], at tooth ``counts``."""
    for i in range(faults.reboot.shape[0]):
        if faults.reboot[i] != 0.0:
            module_restart(twin.modules[i], twin.loops[i])
            faults.boot_time[i] = now
            faults.boot_counts[i] = counts[i]
            faults.boots[i] += 1.0
            faults.reboot[i] = 0.0


class LinkSettings(NamedTuple):
    """The radio's constants for the kernel (see :class:`vtt.sim.link.LinkParams`).

    Attributes:
        ideal: No radio: commands and reports reach their end at once.
        report_every: Module periods between two state reports.
        airtime: Of one state frame [s].
        command_airtime: Of one batched command frame [s].
        loss_probability, burst_start_probability, burst_mean_length,
        duplicate_probability, preserve_order: As in LinkParams.
    """

    ideal: bool
    report_every: int
    airtime: float
    command_airtime: float
    loss_probability: float
    burst_start_probability: float
    burst_mean_length: float
    duplicate_probability: float
    preserve_order: bool


class Outbox(NamedTuple):
    """The host's commands written since the last kernel call, not yet on the down link.

    Attributes:
        messages: (mode, set point, rate) of each command, the first ``waiting[0]`` rows (M, 3).
        links: The member each command goes to, (M,).
        waiting: Commands waiting, (1,).
        draws: The down link's draws (:meth:`vtt.sim.link.RadioLinks.draws_for`), one row
            per send, (rows, 6 + retry limit, M).
        draw_cursor: The next unused row, (1,).
    """

    messages: np.ndarray
    links: np.ndarray
    waiting: np.ndarray
    draws: np.ndarray
    draw_cursor: np.ndarray


def radio_send(
    bank: LinkState,
    now: float,
    links: np.ndarray,
    payloads: np.ndarray,
    airtime: float,
    draws: np.ndarray,
    draw_cursor: np.ndarray,
    radio: LinkSettings,
) -> None:
    """:func:`vtt.sim.link.links_send` of ``payloads[j]`` to ``links[j]`` at ``now`` [s],
    frames of ``airtime`` [s], with the next row of ``draws`` (the j-th message takes the
    row's j-th draws)."""
    if draw_cursor[0] >= draws.shape[0]:
        raise SimulationError("radio draws used up: draw them ahead (draws_for)")
    row = draws[draw_cursor[0]]
    draw_cursor[0] += 1
    k = links.shape[0]
    links_send(
        bank,
        now,
        links,
        payloads,
        airtime,
        LinkDraws(row[0, :k], row[1, :k], row[2, :k], row[3, :k], row[4, :k],
                  row[DRAW_HANDOVER, :k], row[DRAW_BACKOFF:, :k]),
        radio.loss_probability,
        radio.burst_start_probability,
        radio.burst_mean_length,
        radio.duplicate_probability,
    )  # fmt: skip


def outbox_send(
    outbox: Outbox, down: LinkState, faults: FaultArrays, now: float, radio: LinkSettings
) -> None:
    """Hand the waiting commands to the down link at ``now`` [s] as one batched frame (the
    channel settled up to ``now``); those to a module in a burst of link
    loss are lost (:func:`lost_in_burst`)."""
    k = outbox.waiting[0]
    if k == 0:
        return
    links, messages, draws = outbox.links[:k], outbox.messages[:k], outbox.draws
    lost = 0
    for j in range(k):
        if lost_in_burst(down, faults, links[j], now):
            lost += 1
    if lost:  # the rest go (a copy: the backend keeps the outbox's links from tick to tick)
        kept = np.empty(k - lost, dtype=np.int64)
        n = 0
        for j in range(k):
            if now >= faults.link_down_until[links[j]]:
                kept[n] = j
                n += 1
        links, messages = links[kept], messages[kept]
    radio_send(down, now, links, messages, radio.command_airtime, draws, outbox.draw_cursor,
               radio)  # fmt: skip
    outbox.waiting[0] = 0


class TwinArrays(NamedTuple):
    """Everything one :func:`twin_advance` reads and writes: the kernel's one argument
    besides the number of periods (:func:`packed` makes it one object for numba).

    A new field of the twin is one line here (with its value where
    :class:`vtt.sim.backend.SimBackend` builds the record) or one line in one of the
    records below; the kernel reads it as ``twin.name`` (``twin.plant.name``).

    Attributes:
        model, data: Addresses of MuJoCo's model and data.
        plant: The plant's arrays.
        modules: The modules' state and the host's view of them.
        faults: The injected faults.
        down, up: The radio's banks of links (LinkState), each way.
        outbox: The host's commands waiting for the down link, with its draws.
        up_draws, up_draw_cursor: The up link's draws and the next unused row.
        radio: The radio's constants.
        watch, max_speed: What the divergence monitor's quick look reads, and its
            speed limit [m/s].
    """

    model: int
    data: int
    plant: PlantArrays
    modules: ModuleArrays
    faults: FaultArrays
    down: LinkState
    outbox: Outbox
    up: LinkState
    up_draws: np.ndarray
    up_draw_cursor: np.ndarray
    radio: LinkSettings
    watch: StateView
    max_speed: float


TwinRef: Any = None
if not numba.config.DISABLE_JIT:  # type: ignore[attr-defined]  # numba sets its config at run time

    @structref.register
    class TwinRefType(types.StructRef):  # type: ignore[misc]  # numba's classes are untyped
        """numba's type of a :class:`TwinRef`: the fields of :class:`TwinArrays`."""

        def preprocess_fields(self, fields: Any) -> tuple[tuple[str, Any], ...]:
            return tuple((name, types.unliteral(kind)) for name, kind in fields)

    class TwinRef(structref.StructRefProxy):  # type: ignore[misc,no-redef]  # as above
        """A :class:`TwinArrays` held by numba: the records' arrays by reference (the same
        memory), passed to compiled code as one object. numba unboxes each array of an
        argument at every call, ~0.1 us each; this holds ~75, unboxed once."""

    structref.define_proxy(TwinRef, TwinRefType, TwinArrays._fields)


def twin_ref(arrays: TwinArrays) -> Any:
    """A :class:`TwinRef` of the fields of ``arrays`` (compiled)."""
    return TwinRef(*arrays)


class Packer:
    """Makes :class:`TwinArrays` what :func:`twin_advance` takes, for one owner (whose
    arrays keep their types): compiled, a :class:`TwinRef` of them (made again when a
    field is replaced: it holds the arrays, not the record); interpreted
    (``NUMBA_DISABLE_JIT``), the record itself."""

    def __init__(self) -> None:
        self._make = None if TwinRef is None else FastCall(twin_ref)

    def __call__(self, arrays: TwinArrays) -> Any:
        return arrays if self._make is None else self._make(arrays)


def twin_advance(periods: int, arrays: TwinArrays) -> bool:
    """``periods`` module periods of the whole twin; then the divergence monitor's quick
    look (:func:`vtt.sim.stability.looks_healthy`), whose answer it returns.

    First the commands waiting in ``outbox`` go on the down link (:func:`outbox_send`).
    Each period: the modules due to reboot start again; the channel's transmissions up to
    now are decided (:func:`vtt.sim.link.channel_advance`); the commands arrived by now
    reach their modules; every powered module ticks on its sensors' readings (as its
    electronics read them: ``faults``) and sets its PWM; every ``report_every``
    periods each powered module reports its state (over the up link, whose draws
    come from row ``up_draw_cursor[0]`` of ``up_draws``); the reports arrived by now
    update the host's view (a stale duplicate of the same session is dropped); then
    :func:`plant_period`.
    """
    plant, twin, faults, radio = arrays.plant, arrays.modules, arrays.faults, arrays.radio
    down, up, outbox = arrays.down, arrays.up, arrays.outbox
    up_draws, up_draw_cursor = arrays.up_draws, arrays.up_draw_cursor
    model, data, watch, max_speed = arrays.model, arrays.data, arrays.watch, arrays.max_speed
    m = plant.pwm.shape[0]
    report = np.zeros((m, up.payload.shape[2]))
    everyone = np.arange(m)
    # Where the arrived copies go: room for every copy a bank can hold.
    down_size = down.arrival.shape[0] * down.arrival.shape[1]
    up_size = up.arrival.shape[0] * up.arrival.shape[1]
    got_links = np.empty(max(down_size, up_size), dtype=np.int64)
    got_arrivals = np.empty(got_links.shape[0])
    got_seqs = np.empty(got_links.shape[0], dtype=np.int64)
    commands = np.empty((down_size, down.payload.shape[2]))
    reports = np.empty((up_size, up.payload.shape[2]))
    width = twin.host.shape[1]
    # The channel's transmissions up to now (both directions), written out here and below:
    # a call with both banks costs ~1 us, a look at one number (channel_due) nothing.
    if not radio.ideal and channel_due(down.channel, plant.clock[0]):
        channel_advance(down, up, plant.clock[0], radio.preserve_order)
    outbox_send(outbox, down, faults, plant.clock[0], radio)
    for _ in range(periods):
        now = plant.clock[0]
        restart_due_modules(twin, faults, now, plant.tooth_counts)
        if not radio.ideal and channel_due(down.channel, now):
            channel_advance(down, up, now, radio.preserve_order)
        if not radio.ideal and links_due(down, now):
            got = links_deliver(down, now, got_links, got_arrivals, got_seqs, commands)
            for j in range(got):
                i = got_links[j]
                if faults.powered[i] != 0.0:
                    module_command(
                        twin.modules[i], twin.loops[i], commands[j, 0], commands[j, 1],
                        commands[j, 2],
                    )  # fmt: skip
        powered = 0
        for i in range(m):
            if faults.powered[i] == 0.0:
                plant.pwm[i] = 0.0
                continue
            powered += 1
            raw = faults.cell_raw[i]
            if raw != raw:  # a healthy load cell
                raw = float(plant.cell_counts[i])
            plant.pwm[i] = module_tick(
                twin.modules[i],
                twin.loops[i],
                now - faults.boot_time[i],
                raw,
                float(plant.tooth_counts[i] - faults.boot_counts[i]),
            )
        twin.ticks[0] += 1
        if twin.ticks[0] % radio.report_every == 0:
            k = 0
            for i in range(m):
                if faults.powered[i] != 0.0:
                    module_report(twin.modules[i], twin.loops[i], report[i])
                    report[i, REPORT_SESSION] = faults.boots[i]
                    if not lost_in_burst(up, faults, i, now):  # (an ideal link's bank counts)
                        k += 1
            senders = everyone if k == m else np.empty(k, dtype=np.int64)
            if k < m:  # the unpowered send nothing; a burst loses the rest's frames
                k = 0
                for i in range(m):
                    if faults.powered[i] != 0.0 and now >= faults.link_down_until[i]:
                        senders[k] = i
                        k += 1
            if radio.ideal:
                for i in senders:
                    for w in range(width):
                        twin.host[i, w] = report[i, w]
                    faults.host_boots[i] = faults.boots[i]
                    twin.host_changed[i] = 1
            else:
                sent = report if k == m else report[senders]
                radio_send(up, now, senders, sent, radio.airtime, up_draws, up_draw_cursor,
                           radio)  # fmt: skip
        if not radio.ideal and links_due(up, now):
            got = links_deliver(up, now, got_links, got_arrivals, got_seqs, reports)
            for j in range(got):
                i = got_links[j]
                session = reports[j, REPORT_SESSION]
                newer = session > faults.host_boots[i]
                if newer or (session == faults.host_boots[i] and reports[j, 5] >= twin.host[i, 5]):
                    for w in range(width):  # a stale duplicate is dropped
                        twin.host[i, w] = reports[j, w]
                    faults.host_boots[i] = session
                    twin.host_changed[i] = 1
        plant_period(model, data, plant)
    return looks_healthy(watch, max_speed)


def command_modules(
    arrays: TwinArrays, now: float, members: np.ndarray, commands: np.ndarray
) -> None:
    """Commands (mode, set point, rate) straight to ``members`` at ``now`` [s] (an ideal
    link, or stop): the modules whose radio hears them."""
    twin, faults = arrays.modules, arrays.faults
    for j in range(members.shape[0]):
        i = members[j]
        if hears(faults, i, now):
            module_command(
                twin.modules[i], twin.loops[i], commands[j, 0], commands[j, 1], commands[j, 2]
            )


def wire_rows(table: np.ndarray, out: np.ndarray) -> None:
    """:meth:`vtt.core.signals.MemberCommand.wire` of each row of a command table
    (:data:`vtt.core.signals.COMMAND_FIELDS`) into ``out``, (k, 3)."""
    for j in range(table.shape[0]):
        mode = table[j, 0]
        point, rate = 0.0, 0.0
        if mode == MODE_FORCE:
            point, rate = table[j, 1], table[j, 4]
        elif mode == MODE_LENGTH:
            point = table[j, 2]
        elif mode == MODE_PWM:
            point = table[j, 3]
        else:
            mode = float(MODE_HOLD)
        out[j, 0] = mode
        out[j, 1] = point
        out[j, 2] = rate


def send_outbox(arrays: TwinArrays, now: float) -> None:
    """:func:`outbox_send` of the twin's outbox at ``now`` [s], the channel settled first."""
    if not arrays.radio.ideal and channel_due(arrays.down.channel, now):
        channel_advance(arrays.down, arrays.up, now, arrays.radio.preserve_order)
    outbox_send(arrays.outbox, arrays.down, arrays.faults, now, arrays.radio)
