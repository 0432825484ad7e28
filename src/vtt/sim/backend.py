"""The digital twin behind the backend interface: physics plant, simulated modules, radio link.

Two layers, so the emulator can put the real firmware between them:

- :class:`TrussPlant`: MuJoCo physics with every member's spiral-zipper
  actuator and its sensors. PWM in, raw sensor readings out (HX711 counts,
  quadrature counts), as the module electronics see them.
- :class:`SimBackend`: the plant plus one :class:`vttmod.module.MemberModule`
  per member (the firmware's own state machine, at its own rate, on its own
  sensor data) and a radio link each way per module. It implements
  :class:`vtt.core.backend.Backend`, like the hardware bridge.

Time: the plant advances in module periods; within one period every module
holds its PWM, the actuators' extension rates are fixed, and MuJoCo integrates
the rest lengths and the nodes over several physics steps in one call.

The per-period work runs compiled, one call per control tick
(:mod:`vtt.sim.kernel`); the classes here hold its arrays and do, in Python,
what happens once per control tick: the host's commands and observations, the
random draws, the divergence check.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import chain
from types import MappingProxyType
from typing import Any

import mujoco
import numpy as np

from vtt.compile import FastCall
from vtt.core.backend import (
    FAULT_KINDS,
    Backend,
    InjectedFault,
    LinkStatistics,
    MemberLink,
    unsupported,
)
from vtt.core.recorder import Column
from vtt.core.runner import check_period
from vtt.core.signals import (
    MemberCommand,
    MemberCommands,
    ModuleSettings,
    ModuleStates,
    Observation,
    built,
)
from vtt.errors import BackendError, SimulationError
from vtt.sim.actuator import SpiralZipperParams
from vtt.sim.checks import non_negative
from vtt.sim.friction import SLIP_SPEED
from vtt.sim.kernel import (
    C_BREAKAWAY_PWM,
    C_CELL_NOISE_STD,
    C_CELL_PERIOD,
    C_CELL_SCALE,
    C_COUNTS_BAND_FEED,
    C_DRIVE_FRICTION,
    C_FREE_SPEED,
    C_INITIAL_COUNT,
    C_JOINT_ARM,
    C_LENGTH_PER_COUNT,
    C_MODULE_PERIOD,
    C_PHYSICS_STEPS,
    C_SLIP_SPEED,
    C_STALL_FORCE,
    C_TIMESTEP,
    CONSTANTS,
    UP_PAYLOAD_WIDTH,
    LinkSettings,
    ModuleArrays,
    Outbox,
    Packer,
    PlantArrays,
    TwinArrays,
    command_modules,
    no_faults,
    plant_period,
    plant_sense,
    send_outbox,
    twin_advance,
    wire_rows,
)
from vtt.sim.link import ChannelStatistics, LinkParams, RadioLinks, robot_links
from vtt.sim.mjcf import SceneIndex, build_model, reset
from vtt.sim.scene import JOINT_BALL_RADIUS, Scene
from vtt.sim.scene_control import TwinSceneControl
from vtt.sim.sensors import LoadCell, LoadCellParams, ToothCounter, ToothCounterParams
from vtt.sim.stability import DivergenceMonitor, check_timestep
from vtt.truss.parameters import GRAVITY
from vttmod.hardware import LOOP_PERIOD_S, REPORT_PERIOD_MS
from vttmod.member_loop import (
    DEAD_ZONE_PWM,
    DRIVE_FRICTION,
    DRIVE_LOAD_PWM,
    LOOP_SIZE,
    mode_number,
    number,
)
from vttmod.modes import MODE_HOLD, STATUS_FAULTS
from vttmod.module import (
    M_COUNTS,
    M_RAW_LOAD,
    MODULE_SIZE,
    REPORT_FIELDS,
    MemberModule,
    ModuleConfig,
    module_report,
)
from vttmod.protocol import HEADER_SIZE, TAG_SIZE, encode_command, encode_state
from vttmod.sensing import HX711_MAX

#: Bytes on the air of one state frame (the wire protocol's own encoding), for airtime.
STATE_FRAME_BYTES = HEADER_SIZE + len(encode_state(0, 0.0, 0.0, 0, 0, 0, 0)) + TAG_SIZE

#: Period at which each module reports its state to the host [s] (vttmod.hardware).
REPORT_PERIOD = REPORT_PERIOD_MS / 1000.0


def command_frame_bytes(modules: int) -> int:
    """Size of one batched command frame for ``modules`` modules [bytes] (the protocol's)."""
    body = encode_command([(slot, MODE_HOLD, 0.0, 0.0) for slot in range(modules)])
    return HEADER_SIZE + len(body) + TAG_SIZE


#: Default of :attr:`PlantParams.module_spread` (its docstring gives the reasoning).
MODULE_SPREAD = 0.0

#: Largest break-away PWM a module's spread may draw [-]: a drive that needed full PWM
#: to start would never move (the nominal value must be below 1 too).
MAX_BREAKAWAY_PWM = 0.95


@dataclass(frozen=True)
class PlantParams:
    """Hardware of every member: actuator, load cell, tooth counter (see their docstrings).

    Attributes:
        module_spread: Relative spread of the modules' friction from one module to the
            next [-]: each member's drive break-away PWM and joint friction loss are the
            nominal values times ``exp(module_spread * z)``, ``z`` a standard normal
            drawn per member and per quantity from the plant's seed. [estimate,
            identify] Hand-built modules (printed housings, a nylon band, gear motors
            of one lot) never match: dry friction of one material pair varies by some
            tens of percent from part to part. It matters to experiment 3: the double
            tetrahedron is mirror-symmetric in x and in y, and identical modules cancel
            each other's friction across the mirror (docs/cross-axis-coupling.md).
            0 makes every module the nominal one.
    """

    actuator: SpiralZipperParams = field(default_factory=SpiralZipperParams)
    load_cell: LoadCellParams = field(default_factory=LoadCellParams)
    tooth_counter: ToothCounterParams = field(default_factory=ToothCounterParams)
    module_period: float = LOOP_PERIOD_S
    module_spread: float = MODULE_SPREAD

    def __post_init__(self) -> None:
        non_negative(self.module_spread, "module_spread")


@dataclass(frozen=True)
class SimParams:
    """The whole digital twin: plant, radio link and module settings.

    Attributes:
        plant: Actuators, sensors and the module period.
        link: Radio link each way per module; None for an ideal link (no delay, no loss).
        report_period: How often each module sends its state [s].
        module: Overrides of every module's :class:`~vttmod.module.ModuleConfig`
            (gains, dead-zone compensation...).
    """

    plant: PlantParams = field(default_factory=PlantParams)
    link: LinkParams | None = field(default_factory=LinkParams)
    report_period: float = REPORT_PERIOD
    module: Mapping[str, float] = field(default_factory=dict)


class TrussPlant:
    """MuJoCo physics of a scene with its members' actuators and sensors.

    Args:
        scene: What to simulate.
        params: Actuator and sensor parameters.
        seed: Seed of the sensors' noise, offsets and phases.
    """

    def __init__(self, scene: Scene, params: PlantParams | None = None, seed: int = 0) -> None:
        self.params = params = params or PlantParams()
        check_timestep(scene)
        self.scene = scene
        self.timestep = scene.timestep
        self._steps = check_period(params.module_period, self.timestep)
        self.model = build_model(scene)
        self.data = mujoco.MjData(self.model)
        reset(self.model, self.data, scene)
        self.index = index = SceneIndex.of(self.model, scene)
        self.monitor = DivergenceMonitor(self.model, index, self.data)
        truss = scene.truss
        self.member_names = truss.member_names
        cell_rng, counter_rng, spread_rng = np.random.default_rng(seed).spawn(3)
        m = truss.num_members
        # Each module's own friction: break-away PWM and the band's friction loss.
        spread = np.exp(params.module_spread * spread_rng.standard_normal((2, m)))
        breakaway = np.minimum(params.actuator.breakaway_pwm * spread[0], MAX_BREAKAWAY_PWM)
        tendon_ids = np.array(index.member_tendons, dtype=np.int64)
        self.model.tendon_frictionloss[tendon_ids] *= spread[1]
        # Which end of each member its load cell sits at (its module's assembly).
        ends = truss.member_nodes.copy()
        cell_end = spread_rng.integers(0, 2, m)
        self.cell_nodes: Mapping[str, str] = MappingProxyType({})
        if params.load_cell.at_member_end:
            self.cell_nodes = MappingProxyType({
                name: truss.node_names[ends[i, cell_end[i]]]
                for i, name in enumerate(truss.member_names)
            })  # fmt: skip
        bodies = np.asarray(index.node_bodies)[ends]
        cell_body = bodies[np.arange(m), cell_end].astype(np.int64)
        far_body = bodies[np.arange(m), 1 - cell_end].astype(np.int64)
        half_weight = 0.5 * GRAVITY * truss.member_masses
        if not params.load_cell.at_member_end:
            half_weight = np.zeros(m)
        window = params.load_cell.settling_window(params.module_period)
        self.load_cells = cells = LoadCell(params.load_cell, m, cell_rng, window=window)
        # Each module's length is calibrated at assembly as its nodes' centre distance;
        # its counter starts on what it follows: the rest length or the tendon's length.
        self.start_lengths = scene.start_lengths
        band_feed = params.tooth_counter.counts_band_feed
        counted = (index.rest_lengths if band_feed else index.member_lengths)(self.data)
        self.counters = ToothCounter(params.tooth_counter, counted, counter_rng)
        constants = np.zeros(CONSTANTS)
        constants[C_STALL_FORCE] = params.actuator.stall_force
        constants[C_FREE_SPEED] = params.actuator.free_speed
        constants[C_BREAKAWAY_PWM] = params.actuator.breakaway_pwm
        constants[C_DRIVE_FRICTION] = params.actuator.drive_friction
        constants[C_JOINT_ARM] = scene.joint_friction * JOINT_BALL_RADIUS
        constants[C_SLIP_SPEED] = SLIP_SPEED
        constants[C_TIMESTEP] = scene.timestep
        constants[C_MODULE_PERIOD] = params.module_period
        constants[C_PHYSICS_STEPS] = self._steps
        constants[C_CELL_PERIOD] = params.load_cell.period
        constants[C_CELL_NOISE_STD] = params.load_cell.noise_std
        constants[C_CELL_SCALE] = params.load_cell.scale
        constants[C_LENGTH_PER_COUNT] = params.tooth_counter.length_per_count
        constants[C_INITIAL_COUNT] = params.tooth_counter.initial_count
        n = truss.num_nodes
        dofs = np.array(index.node_dofs, dtype=np.int64)
        constants[C_COUNTS_BAND_FEED] = float(band_feed)
        self.arrays = PlantArrays(
            ctrl=self.data.ctrl,
            actuator_force=self.data.actuator_force,
            ten_length=self.data.ten_length,
            xpos=self.data.xpos,
            qvel=self.data.qvel,
            qfrc_applied=self.data.qfrc_applied,
            actuators=np.array(index.member_actuators, dtype=np.int64),
            tendons=tendon_ids,
            member_nodes=np.array(truss.member_nodes, dtype=np.int64),
            node_bodies=np.array(index.node_bodies, dtype=np.int64),
            node_dofs=dofs,
            # a node held on every axis cannot move: no inertia enters the smoothing
            node_inverse_mass=np.where(
                (dofs >= 0).any(axis=1), 1.0 / scene.lumped_node_masses, 0.0
            ),
            node_positions=np.zeros((n, 3)),
            node_velocities=np.zeros((n, 3)),
            joint_forces=np.zeros((n, 3)),
            member_forces_now=np.zeros(m),
            pwm=np.zeros(m),
            breakaway=breakaway,
            forces=np.zeros(m),
            lengths=np.zeros(m),
            l_min=truss.length_limits[:, 0].copy(),
            l_max=truss.length_limits[:, 1].copy(),
            clock=np.zeros(1),
            cell_offset=cells.offset,
            cell_next=cells.next_sample_time,
            cell_time=cells.sample_time,
            cell_counts=cells.counts,
            cell_fresh=cells.fresh,
            noise=cells.noise,
            noise_cursor=cells.cursor,
            tooth_reference=self.counters.reference_length,
            tooth_fraction=self.counters.fraction,
            tooth_counts=np.zeros(m, dtype=np.int64),
            act=self.data.act,
            act_index=np.array(
                [self.model.actuator_actadr[a] for a in index.member_actuators], dtype=np.int64
            ),
            counted=np.zeros(m),
            cell_body=cell_body,
            far_body=far_body,
            cell_half_weight=half_weight,
            cell_force=np.zeros(m),
            cell_history=cells.history,
            cell_history_cursor=cells.history_cursor,
            cell_settled=cells.settled,
            constants=constants,
        )
        self.scene_control = TwinSceneControl(scene, self.model, self.data, self.index)
        self._plant_period = FastCall(plant_period)
        self.reserve_noise(1)
        FastCall(plant_sense)(self.arrays)

    @property
    def time(self) -> float:
        """Plant time [s] (a multiple of the module period)."""
        return float(self.arrays.clock[0])

    @property
    def module_period(self) -> float:
        return self.params.module_period

    def reserve_noise(self, periods: int) -> None:
        """Draw the load cells' noise ahead for ``periods`` more module periods."""
        noise = self.load_cells.noise_for(periods)
        if noise is not self.arrays.noise:
            self.arrays = self.arrays._replace(noise=noise)

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Raw HX711 counts and quadrature counts of every member now, int64 arrays (M,)."""
        return self.arrays.cell_counts.copy(), self.arrays.tooth_counts.copy()

    def actuate(self, pwm: np.ndarray | list[float]) -> None:
        """Motor PWM of every member in [-1, 1], held until the next call."""
        u = np.array(pwm, dtype=float)
        held = self.arrays.pwm
        if u.shape != held.shape or not np.isfinite(u).all():
            raise SimulationError(f"pwm must be {held.size} finite values, got {pwm!r}")
        np.clip(u, -1.0, 1.0, out=held)

    def step_period(self) -> None:
        """Advance one module period: actuator rates from the held PWM, then physics with
        the joints' friction."""
        self.reserve_noise(1)
        self._plant_period(self.model._address, self.data._address, self.arrays)

    def step(self, duration: float) -> None:
        """Advance ``duration`` [s], a whole number of module periods, with the PWM held."""
        for _ in range(self._periods(duration)):
            self.step_period()
        self.monitor.check(self.data)

    def _periods(self, duration: float) -> int:
        if duration == 0:
            return 0
        return check_period(duration, self.params.module_period)

    def module_config(self, i: int) -> dict[str, float]:
        """The :class:`~vttmod.module.ModuleConfig` values that calibrate module ``i``.

        As if each module had been calibrated on the bench: its load cell tared
        unloaded, its length zeroed at assembly (count 0 at the start length).
        """
        a = self.arrays
        tooth = self.params.tooth_counter
        return {
            "l_min": float(a.l_min[i]),
            "l_max": float(a.l_max[i]),
            "metres_per_count": tooth.length_per_count,
            "length_offset": float(self.start_lengths[i])
            - tooth.initial_count * tooth.length_per_count,
            "newtons_per_count": 1.0 / self.params.load_cell.scale,
            "tare_offset": float(self.load_cells.offset[i]),
            "free_speed": self.params.actuator.free_speed,
        }

    def record_columns(self) -> tuple[Column, ...]:
        """The columns of :meth:`record`: true node positions, member forces and lengths,
        rest lengths, each box's position, each external load cell's force, and on a
        free-standing truss (``supports="ground"``) the ground's force on each node."""
        nodes, members = self.scene.truss.num_nodes, len(self.member_names)
        columns = [
            Column("true_node_positions", (nodes, 3), "float64", "m", "node positions (physics)"),
            Column("true_member_forces", (members,), "float64", "N", "member forces (physics)"),
            Column("true_member_lengths", (members,), "float64", "m", "member lengths (physics)"),
            Column("rest_lengths", (members,), "float64", "m", "actuators' rest lengths"),
        ]
        for name in self.index.box_bodies:
            columns.append(
                Column(f"box_{name}_position", (3,), "float64", "m", f"centre of box {name}")
            )
        for name in self.index.load_cells:
            columns.append(
                Column(f"load_cell_{name}", (3,), "float64", "N", f"force on load cell {name}")
            )
        if self.scene.supports == "ground":
            columns.append(
                Column("ground_forces", (nodes, 3), "float64", "N", "ground's force on each node")
            )
        return tuple(columns)

    def record(self) -> dict[str, Any]:
        """True signals for the recorder: node positions, member forces, boxes, load cells."""
        out: dict[str, Any] = {
            "true_node_positions": self.index.node_positions(self.data),
            "true_member_forces": self.arrays.forces.copy(),
            "true_member_lengths": self.arrays.lengths.copy(),
            "rest_lengths": self.index.rest_lengths(self.data),
        }
        for name, body in self.index.box_bodies.items():
            out[f"box_{name}_position"] = self.data.xpos[body].copy()
        for name in self.index.load_cells:
            out[f"load_cell_{name}"] = self.index.load_cell_force(self.data, name)
        if self.scene.supports == "ground":
            out["ground_forces"] = self.index.ground_forces(self.model, self.data)
        return out


#: The modules' config keys that dead-zone compensation sets (:func:`module_overrides`).
_COMPENSATION_KEYS = ("dead_zone_pwm", "drive_load_pwm", "drive_friction")


def module_overrides(settings: ModuleSettings, actuator: SpiralZipperParams) -> dict[str, float]:
    """``settings`` as :class:`~vttmod.module.ModuleConfig` values for the twin's modules:
    dead-zone compensation on gives the modules the actuator's break-away PWM and its load
    term (1 / stall force, drive friction), off the modules' defaults (none)."""
    values: dict[str, float] = {}
    for name, value in settings.given().items():
        if name == "dead_zone_compensation":
            values["dead_zone_pwm"] = actuator.breakaway_pwm if value else DEAD_ZONE_PWM
            values["drive_load_pwm"] = 1.0 / actuator.stall_force if value else DRIVE_LOAD_PWM
            values["drive_friction"] = actuator.drive_friction if value else DRIVE_FRICTION
        else:
            values[name] = value
    return values


def _wire_messages(wire: list[tuple[int, float, float]]) -> np.ndarray:
    """(mode, set point, rate) of each command as the module logic reads a frame, (k, 3):
    a set point or rate that is no number (a bool, a string) arrives as NaN."""
    if all(type(m) is int and type(v) is float and type(r) is float for m, v, r in wire):
        # The usual case: no conversion (one pass over the numbers, no nested lists).
        return np.fromiter(chain.from_iterable(wire), float, 3 * len(wire)).reshape(-1, 3)
    rows = [(mode_number(m), number(v), number(r)) for m, v, r in wire]
    return np.array(rows, dtype=float).reshape(-1, 3)


#: Sends the twin makes room for on every link at once (:meth:`RadioLinks.reserve`), so
#: that it looks at the queues once per so many sends instead of before each.
ROOM_AHEAD = 32


class SimBackend(Backend):
    """The digital twin: plant, one simulated member module per member, radio links.

    Args:
        scene: What to simulate.
        params: Plant, link and module settings.
        seed: Seed of every random process (sensors, radio); the same seed gives
            the same run.
    """

    fault_kinds = tuple(FAULT_KINDS)

    def __init__(self, scene: Scene, params: SimParams | None = None, seed: int = 0) -> None:
        self.params = params = params or SimParams()
        self.plant = TrussPlant(scene, params.plant, seed)
        self.timestep = params.plant.module_period
        self._report_every = check_period(params.report_period, self.timestep)
        names = self.plant.member_names
        m = len(names)
        rngs = np.random.default_rng([seed, 1]).spawn(3)
        # One link each way per module, on one channel. The kernel takes both banks either
        # way; with an ideal link (``_down``, ``_up`` None) these stay empty.
        link = params.link
        self._down_bank, self._up_bank = robot_links(
            link or LinkParams(), m, rngs, self.timestep, UP_PAYLOAD_WIDTH
        )
        self._down: RadioLinks | None = self._down_bank if link is not None else None
        self._up: RadioLinks | None = self._up_bank if link is not None else None
        self._faults = no_faults(m)
        self._no_draws = np.zeros((1, self._down_bank.draws.shape[1], m))
        # Commands wait here from write() to the next kernel call, which sends them.
        self._outbox = Outbox(
            np.zeros((m, 3)), np.zeros(m, dtype=np.int64), np.zeros(1, dtype=np.int64),
            self._no_draws, self._down_bank.draw_cursor,
        )  # fmt: skip
        self._outbox_targets: Sequence[int] = ()
        self._room = [0, 0]  # sends each link of the down, up bank has room for
        command_bytes = command_frame_bytes(m)
        link = link or LinkParams()
        self._radio = LinkSettings(
            ideal=params.link is None,
            report_every=self._report_every,
            airtime=link.airtime(STATE_FRAME_BYTES),
            command_airtime=link.airtime(command_bytes),
            loss_probability=link.loss_probability,
            burst_start_probability=link.burst_start_probability,
            burst_mean_length=link.burst_mean_length,
            duplicate_probability=link.duplicate_probability,
            preserve_order=link.preserve_order,
        )
        self._member_index = {name: i for i, name in enumerate(names)}
        self._names = names
        self._everyone = np.arange(m, dtype=np.int64)
        self._all_members = range(m)
        self._ticks = np.zeros(1, dtype=np.int64)
        self._twin_advance = FastCall(twin_advance)
        self._periods: dict[float, int] = {}  # module periods in each duration advanced
        self._command_modules = FastCall(command_modules)
        self._send_waiting = FastCall(send_outbox)
        self._wire_rows = FastCall(wire_rows)
        self._build_modules(params.module)
        self._started = False
        monitor = self.plant.monitor
        plant = self.plant
        self._arrays = TwinArrays(
            plant.model._address, plant.data._address, plant.arrays, self._twin, self._faults,
            self._down_bank.state, self._outbox, self._up_bank.state, self._no_draws,
            self._up_bank.draw_cursor, self._radio, monitor.view, monitor.max_speed,
        )  # fmt: skip
        self._pack = Packer()
        self._packed = self._pack(self._arrays)

    # --- modules ------------------------------------------------------------------------
    def _build_modules(self, settings: Mapping[str, float]) -> None:
        modules = []  # all or nothing: a bad setting leaves the old modules in place
        for i in range(len(self.plant.member_names)):
            config = ModuleConfig(**{**self.plant.module_config(i), **settings})
            modules.append(MemberModule(config))
        raw, counts = self.plant.sense()
        for module, r, c in zip(modules, raw.tolist(), counts.tolist(), strict=True):
            module.tick(0.0, r, c)  # first reading: length and force known
        # The kernel's arrays take over the modules' state; each MemberModule keeps
        # working on its rows (tests and tools use them).
        m = len(modules)
        flat = np.array([module.flat for module in modules]).reshape(m, MODULE_SIZE)
        loops = np.array([module.loop.flat for module in modules]).reshape(m, LOOP_SIZE)
        host = np.zeros((m, len(REPORT_FIELDS)))
        for i, module in enumerate(modules):
            module.flat, module.loop.flat = flat[i], loops[i]
            module_report(flat[i], loops[i], host[i])
        self._twin = ModuleArrays(flat, loops, host, np.zeros(m, dtype=np.int64), self._ticks)
        self._host_states = ModuleStates(self._names, host.copy())
        self.modules = modules

    def configure(self, settings: ModuleSettings) -> None:
        """Apply module settings, before the run starts (the modules are rebuilt with them);
        once it has, only settings the modules already have are accepted."""
        overrides = module_overrides(settings, self.params.plant.actuator)
        if self._started:
            config = self.modules[0].config
            for key, value in overrides.items():
                if getattr(config, key) != value:
                    name = "dead_zone_compensation" if key in _COMPENSATION_KEYS else key
                    raise unsupported(name, "the run has started; configure before advancing")
            return
        try:
            self._build_modules({**self.params.module, **overrides})
        except ValueError as exc:
            raise BackendError(f"bad module settings: {exc}") from exc
        self.params = replace(self.params, module={**self.params.module, **overrides})

    # The lab's operations go straight to the modules (not over the simulated radio),
    # like the stop path: their frames are sent with retries on the robot.
    def tare(self, members: Sequence[str] | None = None) -> None:
        for name in self.check_members(members):
            self._module_now(name).tare()

    def zero_length(self, lengths: Mapping[str, float]) -> None:
        self.check_members(tuple(lengths))
        for name, length in lengths.items():
            self._module_now(name).zero_length(float(length))

    def _module_now(self, name: str) -> MemberModule:
        """Member ``name``'s module, its last raw readings (which the kernel keeps in its
        flat state only) given back to the wrapper that tares and zeroes it."""
        module = self.modules[self._member_index[name]]
        raw, counts = module.flat[M_RAW_LOAD], module.flat[M_COUNTS]
        module.raw_load = int(raw) if math.isfinite(raw) else None
        module.counts = int(counts) if math.isfinite(counts) else math.nan
        return module

    def reset_faults(self, members: Sequence[str] | None = None, mask: int = STATUS_FAULTS) -> None:
        for name in self.check_members(members):
            module = self.modules[self._member_index[name]]
            kept = module.faults & ~mask & STATUS_FAULTS
            module.reset()
            module.faults = kept

    # --- Backend ------------------------------------------------------------------------
    @property
    def member_names(self) -> tuple[str, ...]:
        return self.plant.member_names

    @property
    def time(self) -> float:
        return self.plant.time

    def read(self) -> Observation:
        changed = self._twin.host_changed
        if any(changed.tolist()):  # reports arrived: the observation's own copy of them
            self._host_states = ModuleStates(self._names, self._twin.host.copy())
            changed[:] = 0
        return built(Observation, self.plant.time, self._host_states)

    def write(self, commands: Mapping[str, MemberCommand]) -> None:
        names = self.plant.member_names
        table = commands.rows_of(names) if isinstance(commands, MemberCommands) else None
        if table is not None:  # every member's, as an array: straight into the messages
            self._write_rows(table)
            return
        index = self._member_index
        if not commands.keys() <= index.keys():
            unknown = sorted(set(commands) - set(index))
            raise BackendError(
                f"commands for unknown members {unknown}; members: {list(self.member_names)}"
            )
        # In member order; every member's command goes to the whole bank at once.
        if len(commands) == len(index):
            targets: Sequence[int] = self._all_members
            wire = [c.wire() for c in map(commands.__getitem__, names)]
        else:
            targets = sorted(index[n] for n in commands)
            wire = [commands[names[i]].wire() for i in targets]
        self._send(targets, _wire_messages(wire))

    def _write_rows(self, table: np.ndarray) -> None:
        """Every member's command, a row of COMMAND_FIELDS each, (M, 5)."""
        if self._down is None:
            messages = np.empty((table.shape[0], 3))
            self._wire_rows(table, messages)
            now = self.plant.time
            self._command_modules(self._kernel_arrays(), now, self._everyone, messages)
            return
        outbox = self._outbox
        if outbox.waiting[0]:
            self._send_outbox()
        self._wire_rows(table, outbox.messages)
        self._wait(self._all_members)

    def _send(self, targets: Sequence[int], messages: np.ndarray) -> None:
        """Commands (k, 3) to the members ``targets`` (sorted): straight to the modules
        over an ideal link; else into the outbox, which the next kernel call sends (at
        this time: it has not moved)."""
        if self._down is None:
            chosen = np.array(targets, dtype=np.int64)
            self._command_modules(self._kernel_arrays(), self.plant.time, chosen, messages)
            return
        outbox = self._outbox
        if outbox.waiting[0]:
            self._send_outbox()
        outbox.messages[: len(targets)] = messages
        self._wait(targets)

    def _wait(self, targets: Sequence[int]) -> None:
        """The outbox's first commands, written, go to ``targets``."""
        outbox = self._outbox
        if targets is not self._outbox_targets:  # (the same for every tick of a run)
            outbox.links[: len(targets)] = targets
            self._outbox_targets = targets
        outbox.waiting[0] = len(targets)

    def _send_outbox(self) -> None:
        """Put the commands still in the outbox on the down link now."""
        self._prepared_outbox()
        self._send_waiting(self._kernel_arrays(), self.plant.time)

    def _kernel_arrays(self, up_draws: np.ndarray | None = None) -> Any:
        """The kernel's argument (:class:`~vtt.sim.kernel.TwinArrays`, packed), made again
        when one of its records was replaced (arrays grown, draws drawn ahead)."""
        a = self._arrays
        draws = a.up_draws if up_draws is None else up_draws
        plant, down, up = self.plant.arrays, self._down_bank.state, self._up_bank.state
        if (
            a.plant is not plant or a.down is not down or a.up is not up
            or a.outbox is not self._outbox or a.up_draws is not draws
            or a.modules is not self._twin
        ):  # fmt: skip
            a = a._replace(plant=plant, modules=self._twin, down=down, up=up,
                           outbox=self._outbox, up_draws=draws)  # fmt: skip
            self._arrays, self._packed = a, self._pack(a)
        return self._packed

    def _prepared_outbox(self) -> Outbox:
        """The outbox with room on the down link and a row of draws for one more send."""
        outbox = self._outbox
        if self._down is not None and outbox.waiting[0]:
            self._make_room(self._down, 0, 1)
            draws = self._down.draws_for(1)
            if draws is not outbox.draws:
                self._outbox = outbox = outbox._replace(draws=draws)
        return outbox

    def _make_room(self, bank: RadioLinks, which: int, sends: int) -> None:
        """Room on every link of ``bank`` (``which``: 0 down, 1 up) for ``sends`` more sends,
        made :data:`ROOM_AHEAD` sends ahead."""
        room = self._room
        if room[which] < sends:
            room[which] = max(sends, ROOM_AHEAD)
            bank.reserve(room[which])
        room[which] -= sends

    def advance(self, duration: float) -> None:
        self._started = True
        periods = self._periods.get(duration)
        if periods is None:
            periods = self._periods[duration] = self.plant._periods(duration)
        plant = self.plant
        monitor = plant.monitor
        if not periods:
            monitor.check(plant.data)
            return
        plant.reserve_noise(periods)
        up = self._up_bank
        draws = self._no_draws
        if self._up is not None:
            sends = periods // self._report_every + 1
            self._make_room(up, 1, sends)
            draws = up.draws_for(sends)
        self._prepared_outbox()
        healthy = self._twin_advance(periods, self._kernel_arrays(draws))
        if healthy:
            monitor.passed(plant.data)
        else:
            monitor.check(plant.data)  # names what went wrong

    def stop(self) -> None:
        # The stop path must always reach the modules: straight to them, not over the radio.
        # What was written before is on its way first, as it would be on the robot.
        self._send_outbox()
        hold = np.zeros((len(self._everyone), 3))
        hold[:, 0] = MODE_HOLD
        self._command_modules(self._kernel_arrays(), self.plant.time, self._everyone, hold)

    def inject(self, fault: InjectedFault) -> None:
        """``fault`` in the twin's module electronics, power or radio (the kernel's
        :class:`~vtt.sim.kernel.FaultArrays`), from the next module period on."""
        self.check_injectable(fault.kind)
        faults = self._faults
        if fault.kind == "link_loss":
            until = self.plant.time + fault.duration
            np.maximum(faults.link_down_until, until, out=faults.link_down_until)
            return
        assert fault.member is not None  # every kind but link_loss names one
        i = self._member_index[self.check_members([fault.member])[0]]
        if fault.kind == "load_cell_stuck":  # frozen at the reading its HX711 gives now
            if math.isnan(faults.cell_raw[i]):
                faults.cell_raw[i] = float(self.plant.arrays.cell_counts[i])
        elif fault.kind == "load_cell_saturated":
            faults.cell_raw[i] = float(HX711_MAX)
        elif fault.kind == "power_off":
            faults.powered[i] = 0.0
        elif fault.kind == "reboot":
            faults.reboot[i] = 1.0

    def record(self) -> dict[str, Any]:
        return self.plant.record()

    @property
    def scene(self) -> TwinSceneControl:
        return self.plant.scene_control

    def record_columns(self) -> tuple[Column, ...]:
        return self.plant.record_columns()

    def channel_statistics(self) -> ChannelStatistics | None:
        """The radio channel's busy time and counts so far (None for an ideal link)."""
        self._send_outbox()
        if self._down is None:
            return None
        self._down.advance(self.plant.time)
        return self._down.channel_statistics()

    def load_cell_nodes(self) -> Mapping[str, str]:
        return self.plant.cell_nodes

    def link_statistics(self) -> LinkStatistics:
        """Per member: states received and lost on the way up, the fraction of commands
        lost on the way down, and the median and 95th percentile of the down plus up
        delays [s]; an ideal link (``link=None``) takes no time and loses only the frames
        of a burst of link loss (``inject``)."""
        self._send_outbox()
        names = self.member_names
        if self._down is None or self._up is None:
            states = int(self._ticks[0]) // self._report_every
            lost = self._up_bank.state.lost
            return LinkStatistics(
                {n: MemberLink(states - int(lost[i]), int(lost[i]), 0.0, 0.0, 0.0)
                 for i, n in enumerate(names)}
            )  # fmt: skip
        members = {}
        for i, name in enumerate(names):
            down, up = self._down.statistics(i), self._up.statistics(i)
            delays = [float(np.percentile(link.latencies, q)) if link.latencies.size else math.nan
                      for link in (down, up) for q in (50, 95)]  # fmt: skip
            members[name] = MemberLink(
                up.delivered - up.duplicated, up.lost, down.loss_rate,
                delays[0] + delays[2], delays[1] + delays[3],
            )  # fmt: skip
        return LinkStatistics(members)
