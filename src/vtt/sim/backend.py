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
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from vtt.core.backend import Backend, InjectedFault, LinkStatistics, MemberLink, unsupported
from vtt.core.recorder import Column
from vtt.core.runner import check_period
from vtt.core.signals import MemberCommand, ModuleSettings, ModuleState, Observation
from vtt.errors import BackendError, SimulationError
from vtt.sim.actuator import SpiralZipperParams, extension_rate
from vtt.sim.faults import inject_twin
from vtt.sim.link import LinkParams, RadioLinks
from vtt.sim.mjcf import SceneIndex, build_model, reset
from vtt.sim.scene import Scene
from vtt.sim.scene_control import TwinSceneControl
from vtt.sim.sensors import LoadCell, LoadCellParams, ToothCounter, ToothCounterParams
from vtt.sim.stability import DivergenceMonitor, check_timestep
from vttmod.hardware import LOOP_PERIOD_S, REPORT_PERIOD_MS
from vttmod.member_loop import DEAD_ZONE_PWM
from vttmod.modes import MODE_HOLD, STATUS_FAULTS
from vttmod.module import MemberModule, ModuleConfig
from vttmod.protocol import HEADER_SIZE, TAG_SIZE, encode_command, encode_state

#: Bytes on the air of one state frame (the wire protocol's own encoding), for airtime.
STATE_FRAME_BYTES = HEADER_SIZE + len(encode_state(0, 0.0, 0.0, 0, 0, 0, 0)) + TAG_SIZE

#: Period at which each module reports its state to the host [s] (vttmod.hardware).
REPORT_PERIOD = REPORT_PERIOD_MS / 1000.0


def command_frame_bytes(modules: int) -> int:
    """Size of one batched command frame for ``modules`` modules [bytes] (the protocol's)."""
    body = encode_command([(slot, MODE_HOLD, 0.0, 0.0) for slot in range(modules)])
    return HEADER_SIZE + len(body) + TAG_SIZE


@dataclass(frozen=True)
class PlantParams:
    """Hardware of every member: actuator, load cell, tooth counter (see their docstrings)."""

    actuator: SpiralZipperParams = field(default_factory=SpiralZipperParams)
    load_cell: LoadCellParams = field(default_factory=LoadCellParams)
    tooth_counter: ToothCounterParams = field(default_factory=ToothCounterParams)
    module_period: float = LOOP_PERIOD_S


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
        self.index = SceneIndex.of(self.model, scene)
        self.monitor = DivergenceMonitor(self.model, self.index, self.data)
        truss = scene.truss
        self.member_names = truss.member_names
        self._limits = (truss.length_limits[:, 0].copy(), truss.length_limits[:, 1].copy())
        cell_rng, counter_rng = np.random.default_rng(seed).spawn(2)
        m = truss.num_members
        self.load_cells = LoadCell(params.load_cell, m, cell_rng)
        self.start_lengths = self.index.member_lengths(self.data)
        self.counters = ToothCounter(params.tooth_counter, self.start_lengths, counter_rng)
        self._pwm = np.zeros(m)
        self._base_frictionloss = self.model.tendon_frictionloss[self.index.member_tendons].copy()
        self.scene_control = TwinSceneControl(scene, self.model, self.data, self.index)
        self._time = 0.0
        self._sense()

    @property
    def time(self) -> float:
        """Plant time [s] (a multiple of the module period)."""
        return self._time

    @property
    def module_period(self) -> float:
        return self.params.module_period

    def _sense(self) -> None:
        forces = self.index.member_forces(self.data)
        lengths = self.index.member_lengths(self.data)
        self._reading = self.load_cells.update(self._time, forces)
        self._counts = self.counters.count(lengths)
        self._forces, self._lengths = forces, lengths

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Raw HX711 counts and quadrature counts of every member now, int64 arrays (M,)."""
        return self._reading.counts, self._counts

    def actuate(self, pwm: np.ndarray | list[float]) -> None:
        """Motor PWM of every member in [-1, 1], held until the next call."""
        u = np.array(pwm, dtype=float)
        if u.shape != self._pwm.shape or not np.isfinite(u).all():
            raise SimulationError(f"pwm must be {self._pwm.size} finite values, got {pwm!r}")
        np.minimum(u, 1.0, out=u)
        np.maximum(u, -1.0, out=u)
        self._pwm = u

    def step_period(self) -> None:
        """Advance one module period: actuator rates from the held PWM, the joints' friction
        from the member forces, then physics."""
        rates = extension_rate(
            self.params.actuator, self._pwm, self._forces, self._lengths, self._limits
        )
        self.index.set_extension_rates(self.data, rates)
        coefficient = self.scene.member_friction_coefficient
        if coefficient:  # load-dependent joint friction, held over the period
            friction = np.abs(self._forces)
            friction *= coefficient
            friction += self._base_frictionloss
            self.model.tendon_frictionloss[self.index.member_tendons] = friction
        mujoco.mj_step(self.model, self.data, self._steps)
        self._time += self.params.module_period
        self._sense()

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
        lo, hi = self._limits
        tooth = self.params.tooth_counter
        return {
            "l_min": float(lo[i]),
            "l_max": float(hi[i]),
            "metres_per_count": tooth.length_per_count,
            "length_offset": float(self.start_lengths[i])
            - tooth.initial_count * tooth.length_per_count,
            "newtons_per_count": 1.0 / self.params.load_cell.scale,
            "tare_offset": float(self.load_cells.offset[i]),
            "free_speed": self.params.actuator.free_speed,
        }

    def record_columns(self) -> tuple[Column, ...]:
        """The columns of :meth:`record`: true node positions, member forces and lengths,
        rest lengths, each box's position, each external load cell's force."""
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
        return tuple(columns)

    def record(self) -> dict[str, Any]:
        """True signals for the recorder: node positions, member forces, boxes, load cells."""
        out: dict[str, Any] = {
            "true_node_positions": self.index.node_positions(self.data),
            "true_member_forces": self._forces.copy(),
            "true_member_lengths": self._lengths.copy(),
            "rest_lengths": self.index.rest_lengths(self.data),
        }
        for name, body in self.index.box_bodies.items():
            out[f"box_{name}_position"] = self.data.xpos[body].copy()
        for name in self.index.load_cells:
            out[f"load_cell_{name}"] = self.index.load_cell_force(self.data, name)
        return out


def module_overrides(settings: ModuleSettings, actuator: SpiralZipperParams) -> dict[str, float]:
    """``settings`` as :class:`~vttmod.module.ModuleConfig` values for the twin's modules:
    dead-zone compensation on sets the dead-zone PWM to the actuator's break-away PWM."""
    values: dict[str, float] = {}
    for name, value in settings.given().items():
        if name == "dead_zone_compensation":
            values["dead_zone_pwm"] = actuator.breakaway_pwm if value else DEAD_ZONE_PWM
        else:
            values[name] = value
    return values


def _state_of(module: MemberModule) -> ModuleState:
    """What ``module`` reports now."""
    return ModuleState(
        module.length, module.force, module.pwm, module.mode, module.status, module.time
    )


class SimBackend(Backend):
    """The digital twin: plant, one simulated member module per member, radio links.

    Args:
        scene: What to simulate.
        params: Plant, link and module settings.
        seed: Seed of every random process (sensors, radio); the same seed gives
            the same run.
    """

    def __init__(self, scene: Scene, params: SimParams | None = None, seed: int = 0) -> None:
        self.params = params = params or SimParams()
        self.plant = TrussPlant(scene, params.plant, seed)
        self.timestep = params.plant.module_period
        self._report_every = check_period(params.report_period, self.timestep)
        names = self.plant.member_names
        down_rng, up_rng = np.random.default_rng([seed, 1]).spawn(2)
        self._down = self._up = None
        if params.link is not None:  # one link each way per module
            self._down = RadioLinks(params.link, len(names), down_rng)
            self._up = RadioLinks(params.link, len(names), up_rng)
        self._member_index = {name: i for i, name in enumerate(names)}
        self._build_modules(params.module)
        self._command_bytes = command_frame_bytes(len(names))
        self._ticks = 0
        self._host_states = [_state_of(m) for m in self.modules]
        self._started = False

    # --- modules ------------------------------------------------------------------------
    def _build_modules(self, settings: Mapping[str, float]) -> None:
        modules = []  # all or nothing: a bad setting leaves the old modules in place
        for i in range(len(self.plant.member_names)):
            config = ModuleConfig(**{**self.plant.module_config(i), **settings})
            modules.append(MemberModule(config))
        raw, counts = self.plant.sense()
        for module, r, c in zip(modules, raw, counts, strict=True):
            module.tick(0.0, int(r), int(c))  # first reading: length and force known
        self.modules = modules

    def configure(self, settings: ModuleSettings) -> None:
        """Apply module settings, before the run starts (the modules are rebuilt with them);
        once it has, only settings the modules already have are accepted."""
        overrides = module_overrides(settings, self.params.plant.actuator)
        if self._started:
            config = self.modules[0].config
            for key, value in overrides.items():
                if getattr(config, key) != value:
                    name = "dead_zone_compensation" if key == "dead_zone_pwm" else key
                    raise unsupported(name, "the run has started; configure before advancing")
            return
        try:
            self._build_modules({**self.params.module, **overrides})
        except ValueError as exc:
            raise BackendError(f"bad module settings: {exc}") from exc
        self.params = replace(self.params, module={**self.params.module, **overrides})
        self._host_states = [_state_of(m) for m in self.modules]

    # The lab's operations go straight to the modules (not over the simulated radio),
    # like the stop path: their frames are sent with retries on the robot.
    def tare(self, members: Sequence[str] | None = None) -> None:
        for name in self.check_members(members):
            self.modules[self._member_index[name]].tare()

    def zero_length(self, lengths: Mapping[str, float]) -> None:
        self.check_members(tuple(lengths))
        for name, length in lengths.items():
            self.modules[self._member_index[name]].zero_length(float(length))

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
        return Observation(
            self.plant.time, dict(zip(self.plant.member_names, self._host_states, strict=True))
        )

    def write(self, commands: Mapping[str, MemberCommand]) -> None:
        now = self.plant.time
        index = self._member_index
        if not commands.keys() <= index.keys():
            unknown = sorted(set(commands) - set(index))
            raise BackendError(
                f"commands for unknown members {unknown}; members: {list(self.member_names)}"
            )
        # In member order; every member's command goes to the whole bank at once.
        members = None if len(commands) == len(index) else sorted(index[n] for n in commands)
        targets = range(len(index)) if members is None else members
        names = self.plant.member_names
        messages = [commands[names[i]].wire() for i in targets]
        if self._down is None:
            for i, (mode, setpoint, rate) in zip(targets, messages, strict=True):
                self.modules[i].command(mode, setpoint, now, rate)
        else:
            self._down.send(now, messages, self._command_bytes, members)

    def advance(self, duration: float) -> None:
        self._started = True
        for _ in range(self.plant._periods(duration)):
            self._tick()
        self.plant.monitor.check(self.plant.data)

    def _tick(self) -> None:
        plant = self.plant
        now = plant.time
        modules = self.modules
        down, up = self._down, self._up
        if down is not None and down.next_arrival() <= now:
            for i, (mode, setpoint, rate) in down.deliver(now):
                modules[i].command(mode, setpoint, now, rate)
        raw, counts = plant.sense()
        raw, counts = raw.tolist(), counts.tolist()  # Python ints, as on the device
        ticks = zip(modules, raw, counts, strict=True)
        plant.actuate([m.tick(now, r, c) for m, r, c in ticks])
        self._ticks += 1
        if self._ticks % self._report_every == 0:
            states = [_state_of(m) for m in modules]
            if up is None:
                self._host_states = states
            else:
                up.send(now, states, STATE_FRAME_BYTES)
        if up is not None and up.next_arrival() <= now:
            host = self._host_states
            for i, state in up.deliver(now):
                if state.time >= host[i].time:  # drop stale duplicates
                    host[i] = state
        plant.step_period()

    def stop(self) -> None:
        # The stop path must always reach the modules: straight to them, not over the radio.
        now = self.plant.time
        for module in self.modules:
            module.command(MODE_HOLD, 0.0, now)

    def record(self) -> dict[str, Any]:
        return self.plant.record()

    @property
    def scene(self) -> TwinSceneControl:
        return self.plant.scene_control

    def inject(self, fault: InjectedFault) -> None:
        inject_twin(self, fault)

    def record_columns(self) -> tuple[Column, ...]:
        return self.plant.record_columns()

    def link_statistics(self) -> LinkStatistics:
        """Per member: states received and lost on the way up, the fraction of commands
        lost on the way down, and the median and 95th percentile of the down plus up
        delays [s]; an ideal link (``link=None``) loses nothing and takes no time."""
        names = self.member_names
        if self._down is None or self._up is None:
            states = self._ticks // self._report_every
            return LinkStatistics({n: MemberLink(states, 0, 0.0, 0.0, 0.0) for n in names})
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
