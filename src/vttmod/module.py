"""The member module's logic, minus hardware and radio.

The firmware, the simulated modules of the digital twin and the emulator all
run this one state machine: :meth:`MemberModule.command` when a command frame
arrives, :meth:`MemberModule.tick` once per loop period with the raw sensor
readings, and the returned PWM goes to the motor driver.

MicroPython-compatible: plain classes, only ``math``.

Safety rules, in the order :meth:`MemberModule.tick` applies them:

- a latched fault (``STATUS_FAULTS``) holds the motor at PWM 0 and the mode at
  HOLD until :meth:`MemberModule.reset`:
  ``STATUS_SENSOR`` for a load-cell reading that is not an integer strictly
  inside the HX711 range (saturated edges included), or a raw value identical
  for ``stuck_samples`` ticks in a row while the PWM was nonzero (a live load
  cell always jitters by a few counts);
  ``STATUS_LENGTH_RANGE`` for a length outside [l_min - margin, l_max + margin]
  or not a finite number;
  ``STATUS_OVERFORCE`` for |force| > force_limit;
- the watchdog: ``watchdog_periods`` ticks without a valid command switch to
  HOLD with ``STATUS_WATCHDOG``, until the next valid command;
- then :class:`~vttmod.member_loop.MemberLoop` (its own length-limit guard,
  saturation and garbage rules).
"""

import math

from vttmod.hardware import FREE_SPEED, MEMBER_LENGTH_MAX, MEMBER_LENGTH_MIN
from vttmod.member_loop import (
    DEAD_ZONE_BAND_N,
    DEAD_ZONE_PWM,
    FORCE_KI,
    FORCE_KP,
    LENGTH_KI,
    LENGTH_KP,
    LENGTH_PWM_MAX,
    LOOP_PERIOD_S,
    MemberLoop,
    as_float,
    is_finite_number,
)
from vttmod.modes import (
    MODE_FORCE,
    MODE_HOLD,
    MODE_LENGTH,
    MODE_NAMES,
    MODE_PWM,
    STATUS_FAULTS,
    STATUS_LENGTH_RANGE,
    STATUS_LIMIT_GUARD,
    STATUS_OVERFORCE,
    STATUS_REJECTED,
    STATUS_SATURATED,
    STATUS_SENSOR,
    STATUS_WATCHDOG,
)
from vttmod.sensing import (
    METRES_PER_COUNT,
    NEWTONS_PER_COUNT,
    force_from_raw,
    hx711_in_range,
    length_from_counts,
    length_offset_for,
)

INF = float("inf")
NAN = float("nan")

# (name, default, minimum, maximum, type). The defaults not taken from member_loop
# or sensing are set here, with their reasoning:
#  l_min, l_max: the member stroke (vttmod.hardware); the host writes each member's
#    own limits here.
#  force_limit: over-force fault threshold, above the 250 N compression the
#    members are rated for (MEMBER_FORCE_LIMITS) so control overshoot does not trip it.
#  length_margin: how far outside [l_min, l_max] the length may read before it is
#    a fault rather than a guard stop: a few mm of coasting plus a bad zero.
#  watchdog_periods: 20 ticks (0.2 s at 100 Hz) rides out a few lost ESP-NOW
#    frames from a 50 Hz host, and stops a member well before it travels 1 cm.
#  length_offset: count 0 (power-up) reads l_min, a fully retracted member;
#    zero_length() sets the real value.
#  free_speed: extension rate at full PWM and no load [m/s], to turn the host's
#    rate feed-forward into PWM (vttmod.hardware; the twin's actuator starts from the
#    same values, which calibration refines).
#  stuck_samples: 2 s at 100 Hz of an identical raw reading while driving; 0
#    disables the check (for a noiseless simulated load cell).
_FIELDS = (
    ("l_min", MEMBER_LENGTH_MIN, 0.0, INF, float),
    ("l_max", MEMBER_LENGTH_MAX, 0.0, INF, float),
    ("force_limit", 300.0, 0.0, INF, float),
    ("length_margin", 0.05, 0.0, INF, float),
    ("force_kp", FORCE_KP, 0.0, INF, float),
    ("force_ki", FORCE_KI, 0.0, INF, float),
    ("length_kp", LENGTH_KP, 0.0, INF, float),
    ("length_ki", LENGTH_KI, 0.0, INF, float),
    ("length_pwm_max", LENGTH_PWM_MAX, 0.0, 1.0, float),
    ("length_tolerance_counts", 1.0, 0.0, INF, float),
    ("dead_zone_pwm", DEAD_ZONE_PWM, 0.0, 1.0, float),
    ("dead_zone_band", DEAD_ZONE_BAND_N, 0.0, INF, float),
    ("period_s", LOOP_PERIOD_S, 1e-4, 1.0, float),
    ("watchdog_periods", 20, 1, 1000000, int),
    ("metres_per_count", METRES_PER_COUNT, -1.0, 1.0, float),
    ("length_offset", 0.6, -INF, INF, float),
    ("newtons_per_count", NEWTONS_PER_COUNT, -INF, INF, float),
    ("tare_offset", 0.0, -INF, INF, float),
    ("stuck_samples", 200, 0, 1000000, int),
    ("free_speed", FREE_SPEED, 1e-6, INF, float),
)
_FIELD_NAMES = [field[0] for field in _FIELDS]


class ModuleConfig:
    """Everything a member module stores about itself, with defaults.

    Attributes (units): l_min, l_max, length_margin [m]; force_limit [N];
    force_kp [PWM/N], force_ki [PWM/(N s)]; length_kp [PWM/m], length_ki
    [PWM/(m s)]; length_pwm_max [PWM]; length_tolerance_counts [counts];
    dead_zone_pwm [PWM], dead_zone_band [N]; period_s [s]; watchdog_periods
    [ticks]; metres_per_count [m], length_offset (length at count 0) [m];
    newtons_per_count [N], tare_offset (raw reading at zero force) [counts];
    stuck_samples [ticks].

    ``ModuleConfig(watchdog_periods=5)`` overrides defaults; bad values raise
    ValueError naming the key and the valid range.
    """

    def __init__(self, **values):
        for name, default, _lo, _hi, _kind in _FIELDS:
            setattr(self, name, default)
        self.update(values)

    def update(self, values):
        """Set the keys of ``values`` (a dict), all or nothing."""
        checked = {}
        for name in values:
            if name not in _FIELD_NAMES:
                raise ValueError(f"unknown module config key {name!r}; valid: {_FIELD_NAMES}")
        for name, _default, lo, hi, kind in _FIELDS:
            value = values[name] if name in values else getattr(self, name)
            ok = is_finite_number(value) and lo <= value <= hi
            if kind is int:
                ok = ok and value == int(value)
            if not ok:
                what = "an integer" if kind is int else "a finite number"
                raise ValueError(
                    f"module config {name} must be {what} in [{lo!r}, {hi!r}], got {value!r}"
                )
            checked[name] = kind(value)
        if not checked["l_min"] < checked["l_max"]:
            raise ValueError(
                f"module config needs l_min < l_max, got {checked['l_min']!r}, {checked['l_max']!r}"
            )
        for name in ("metres_per_count", "newtons_per_count"):
            if checked[name] == 0.0:
                raise ValueError(f"module config {name} must be nonzero")
        for name in checked:
            setattr(self, name, checked[name])

    @classmethod
    def from_dict(cls, values):
        """A config from a dict (as read from the module's JSON file); missing keys default."""
        return cls(**values)

    def to_dict(self):
        """All keys and values, as a plain dict (for the module's JSON file)."""
        return {name: getattr(self, name) for name in _FIELD_NAMES}


class MemberModule:
    """One member module's state machine: commands in, PWM out.

    Args:
        config: A :class:`ModuleConfig` (default values if None).
    """

    def __init__(self, config=None):
        self.config = ModuleConfig() if config is None else config
        cfg = self.config
        self.loop = MemberLoop(
            force_kp=cfg.force_kp,
            force_ki=cfg.force_ki,
            length_kp=cfg.length_kp,
            length_ki=cfg.length_ki,
            length_pwm_max=cfg.length_pwm_max,
            length_tolerance=cfg.length_tolerance_counts * abs(cfg.metres_per_count),
            dead_zone_pwm=cfg.dead_zone_pwm,
            dead_zone_band=cfg.dead_zone_band,
            l_min=cfg.l_min,
            l_max=cfg.l_max,
        )
        self.faults = 0
        self.watchdog = False
        self.rejected = False
        self.time = 0.0
        self.raw_load = None
        self.counts = 0
        self.force = NAN
        self.length = NAN
        self.pwm = 0.0
        self._last_time = None
        self._ticks_since_command = 0
        self._stuck_ticks = 0

    def command(self, mode, setpoint, now, rate=0.0):
        """A command from the host: ``mode`` with ``setpoint`` (force [N], length [m] or
        PWM; ignored for HOLD), received at module time ``now`` [s].

        Rejected (False, ``STATUS_REJECTED`` until the next valid command, last
        valid command kept) for an unknown mode, or a set point that is not a
        finite number or lies outside its range: |force| <= force_limit, length
        in [l_min, l_max], |PWM| <= 1. A valid command feeds the watchdog and ends
        a watchdog hold; while a fault is latched it changes nothing else.
        """
        cfg = self.config
        valid = not isinstance(mode, bool) and mode in MODE_NAMES
        if valid and mode != MODE_HOLD:
            valid = is_finite_number(setpoint)
            if valid and mode == MODE_FORCE:
                valid = abs(setpoint) <= cfg.force_limit
            elif valid and mode == MODE_LENGTH:
                valid = cfg.l_min <= setpoint <= cfg.l_max
            elif valid and mode == MODE_PWM:
                valid = abs(setpoint) <= 1.0
        feedforward = 0.0
        if valid and mode == MODE_FORCE:
            valid = is_finite_number(rate)
            if valid:
                feedforward = rate / cfg.free_speed
                valid = -1.0 <= feedforward <= 1.0
        if not valid:
            self.rejected = True
            return False
        self.rejected = False
        self.watchdog = False
        self._ticks_since_command = 0
        if not self.faults:
            self.loop.set_mode(mode, setpoint, feedforward)
        return True

    def tick(self, now, raw_load, counts):
        """One loop period: raw HX711 reading and quadrature count in, PWM in [-1, 1] out.

        Args:
            now: Module clock [s]. The loop integrates over ``now`` minus the
                previous tick's time when that lies in (0, 4 periods], else over
                the nominal period (first tick, clock jump, garbage time).
            raw_load: Signed HX711 reading [counts].
            counts: Quadrature count [counts].
        """
        cfg = self.config
        dt = self._advance_clock(now)
        self.counts = counts
        raw_ok = hx711_in_range(raw_load)
        if raw_ok and raw_load == self.raw_load and self.pwm != 0.0:
            self._stuck_ticks += 1
        else:
            self._stuck_ticks = 0
        self.raw_load = raw_load
        if raw_ok:
            self.force = force_from_raw(raw_load, cfg.newtons_per_count, cfg.tare_offset)
        else:
            self.force = NAN
            self.faults |= STATUS_SENSOR
        if cfg.stuck_samples and self._stuck_ticks >= cfg.stuck_samples:
            self.faults |= STATUS_SENSOR
        if is_finite_number(counts):
            self.length = length_from_counts(counts, cfg.metres_per_count, cfg.length_offset)
        else:
            self.length = NAN
        if not (cfg.l_min - cfg.length_margin <= self.length <= cfg.l_max + cfg.length_margin):
            self.faults |= STATUS_LENGTH_RANGE  # NaN included
        if raw_ok and abs(self.force) > cfg.force_limit:
            self.faults |= STATUS_OVERFORCE
        self._ticks_since_command += 1
        if self._ticks_since_command >= cfg.watchdog_periods:
            if not self.watchdog:
                self.watchdog = True
                self.loop.set_mode(MODE_HOLD)
            self._ticks_since_command = cfg.watchdog_periods  # no overflow on long silences
        if self.faults:
            self.loop.set_mode(MODE_HOLD)
        self.pwm = self.loop.step(dt, self.force, self.length)
        return self.pwm

    def _advance_clock(self, now):
        period = self.config.period_s
        now = as_float(now)
        dt = period
        if math.isfinite(now):
            if self._last_time is not None and 0.0 < now - self._last_time <= 4.0 * period:
                dt = now - self._last_time
            self._last_time = now
            self.time = now
        else:
            self.time += period
        return dt

    @property
    def status(self):
        """OR of the ``STATUS_*`` bits."""
        status = self.faults
        if self.watchdog:
            status |= STATUS_WATCHDOG
        if self.rejected:
            status |= STATUS_REJECTED
        loop_bits = STATUS_SATURATED | STATUS_LIMIT_GUARD | STATUS_SENSOR | STATUS_REJECTED
        return status | (self.loop.status & loop_bits)

    @property
    def mode(self):
        return self.loop.mode

    def reset(self):
        """Clear the latched faults; the module stays in HOLD until the next command."""
        self.faults &= ~STATUS_FAULTS
        self._stuck_ticks = 0
        self.loop.set_mode(MODE_HOLD)

    def tare(self):
        """Make the last raw load-cell reading the zero-force offset. False if it was invalid."""
        if not hx711_in_range(self.raw_load):
            return False
        self.config.tare_offset = float(self.raw_load)
        return True

    def zero_length(self, length_m):
        """Make the last quadrature count read as ``length_m`` [m]; the length loop's set
        point becomes ``length_m`` (it holds here). False for a non-finite length or count."""
        if not (is_finite_number(length_m) and is_finite_number(self.counts)):
            return False
        self.config.length_offset = length_offset_for(
            self.counts, float(length_m), self.config.metres_per_count
        )
        self.length = float(length_m)
        self.loop.length_setpoint = self.length
        return True

    def restart_config(self):
        """The config to store for the next boot: as :meth:`ModuleConfig.to_dict`, with the
        length offset moved so that count 0 (the counter after a reboot) reads the current
        length. The spiral zipper is not back-drivable, so the length survives power-off;
        the firmware writes this whenever the motor comes to rest."""
        values = self.config.to_dict()
        if math.isfinite(self.length):
            values["length_offset"] = self.length
        return values

    def state(self):
        """What the module reports: a plain dict of length [m], counts, force [N], pwm,
        mode, status and module time [s] (the fields of ``vtt.core.signals.ModuleState``)."""
        return {
            "length": self.length,
            "counts": self.counts,
            "force": self.force,
            "pwm": self.pwm,
            "mode": self.loop.mode,
            "status": self.status,
            "time": self.time,
        }
