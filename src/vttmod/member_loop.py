"""The member's low-level loops: force PI (paper eq. 7), length loop, mode switching.

MicroPython-compatible: plain classes and functions, only ``math``.

Sign conventions (docs/design.md): force ``lambda > 0`` is compression (the member
pushes its nodes apart); ``pwm > 0`` extends the actuator. Extending a member
that pushes against its nodes raises its compression, so both loops have
positive gains: more force (or length) wanted -> positive PWM.

Rules for garbage input (the loop never raises in :meth:`MemberLoop.step` and
never outputs NaN or a PWM outside [-1, 1]):

- a non-finite or out-of-range set point, or an unknown mode, is rejected: the
  last valid mode and set point are kept and ``STATUS_REJECTED`` is reported
  until the next accepted :meth:`MemberLoop.set_mode`;
- a non-finite or negative gain is rejected the same way (:meth:`MemberLoop.set_gains`);
  huge finite gains are allowed, the clamp bounds their effect;
- a non-finite measurement that the active mode needs (force in force mode,
  length in any driving mode, since the length-limit guard needs it) gives
  PWM 0 for that step (the spiral zipper is not back-drivable: 0 holds) and
  ``STATUS_SENSOR`` for that step, without touching the integrator;
- ``dt <= 0`` or non-finite: no integration that step; ``dt`` above
  :data:`DT_MAX_S` integrates only ``DT_MAX_S`` (a late step must not dump a
  huge increment into the integrator).
"""

import math

from vttmod.hardware import LOOP_PERIOD_S
from vttmod.modes import (
    MODE_FORCE,
    MODE_HOLD,
    MODE_LENGTH,
    MODE_NAMES,
    MODE_PWM,
    STATUS_LIMIT_GUARD,
    STATUS_REJECTED,
    STATUS_SATURATED,
    STATUS_SENSOR,
)
from vttmod.sensing import METRES_PER_COUNT

INF = float("inf")
NAN = float("nan")

# --- Default gains and loop period: the one place they are set. -------------------------------
# The paper gives none of them; they are starting points to be recalibrated on the
# test bench (they are parameters of MemberLoop and of the module's stored config).

#: Force loop proportional gain [PWM per N]. About 1 / (force range): a 100 N
#: error asks for full PWM. The paper's forces span 10..200 N.
FORCE_KP = 0.01

#: Force loop integral gain [PWM per (N s)]. The integrator must carry the
#: output through the spiral zipper's dead zone (a break-away PWM of about a
#: quarter of full scale): at 0.05, a 5 N error (the paper's 5 % at 100 N)
#: builds 0.25 PWM in 1 s. Slower and the low-force holds sit in the dead zone,
#: short of the set point; much faster and the steps at break-away ring.
FORCE_KI = 0.05

#: Break-away PWM of the spiral zipper for dead-zone compensation [PWM]. 0 disables
#: the compensation. The paper reports a dead zone but not its width; the true value
#: is identified on the bench (the simulator's actuator model owns its own estimate).
DEAD_ZONE_PWM = 0.0

#: Force error band around zero in which no dead-zone compensation is added [N]:
#: a few load-cell noise amplitudes, so the compensation does not chatter at rest.
DEAD_ZONE_BAND_N = 1.0

#: Length loop proportional gain [PWM per m]. With an estimated top speed of about
#: 5 cm/s at full PWM (118 RPM gear motor), 100 /m gives a loop time constant of
#: about 0.2 s, and full PWM for errors above 1 cm.
LENGTH_KP = 100.0

#: Length loop integral gain [PWM per (m s)]. It pushes through the dead zone where
#: the proportional term alone stalls a few millimetres short.
LENGTH_KI = 200.0

#: Largest PWM the length loop commands [PWM]: pure length moves are positioning
#: moves, done below full speed so the tooth count is not overrun.
LENGTH_PWM_MAX = 0.8

#: Length error band in which the length loop does not drive [m]: one quadrature
#: count, so it does not dither between two adjacent counts.
LENGTH_TOLERANCE_M = METRES_PER_COUNT

#: Time constant with which the length integrator is bled to zero inside the
#: tolerance band [s]: the output fades out and the motor stops (PWM 0 holds).
LENGTH_BLEED_S = 0.05

#: Integrator term below which the bleed sets it to exactly 0 [PWM] (far inside the dead zone).
LENGTH_BLEED_FLOOR = 1e-4

#: Largest error magnitude used [N or m]: an overflowed error (huge set point minus
#: huge measurement) is limited to this, which still fits a single-precision float.
ERROR_MAX = 1e30

#: Longest step integrated at once [s] (ten loop periods).
DT_MAX_S = 10 * LOOP_PERIOD_S


def is_finite_number(value):
    """True when ``value`` is an int or float (not bool) with a finite value."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # CPython: an int too large for a float
        return False


def as_float(value):
    """``value`` as a float, NaN when it is not a number or does not fit."""
    if isinstance(value, bool):
        return NAN
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return NAN


def clamp(value, lo, hi):
    """``value`` limited to [lo, hi]; NaN gives 0 clamped to [lo, hi] (never NaN out)."""
    if value != value:
        value = 0.0
    if value > hi:
        return hi
    if value < lo:
        return lo
    return value


def dead_zone_compensation(demand, error, dead_zone_pwm, band):
    """Shift a nonzero ``demand`` [PWM] away from zero by the break-away PWM.

    Rule: if ``dead_zone_pwm > 0`` and ``|error| > band`` and ``demand != 0``,
    return ``demand + sign(demand) * dead_zone_pwm``, else ``demand`` unchanged.
    The shift follows the demand (the direction the loop asks to move), not the
    error; inside the band the motor is left in its dead zone so it rests
    without chatter.
    """
    if dead_zone_pwm > 0.0 and demand != 0.0 and abs(error) > band:
        return demand + math.copysign(dead_zone_pwm, demand)
    return demand


def pi_step(i_term, error, dt, kp, ki, lo, hi, pwm_max=1.0, dead_zone_pwm=0.0, dead_zone_band=0.0):
    """One step of the PI law u = k_P e + k_I integral(e dt); Eq. (7) of the paper.

    Eq. (7) is the member force loop, ``e = lambda_cmd - lambda_curr`` [N]; the
    length loop reuses the same law on the length error [m].

    The integrator is kept as its contribution ``i_term = k_I integral(e dt)``
    [PWM], so a gain change does not make the output jump.

    Anti-windup by clamping the integrator to the output limits: an integration
    step never takes the integrator term beyond [lo, hi] (the mode's PWM range,
    or 0 on the side the length-limit guard blocks), and the term always stays
    inside [-pwm_max, pwm_max]. So while the output is clamped the integrator
    stops growing at the limit, and once the error reverses the output leaves
    saturation on the very next step (``i_term <= hi`` and ``k_P e < 0`` give
    ``u < hi``; with dead-zone compensation, once ``k_P |e| > dead_zone_pwm``).
    Clamping at the limit, rather than freezing the integrator where saturation
    began, keeps a term that matches a saturated steady state, so leaving
    saturation does not undershoot.

    Args:
        i_term: Integrator term before the step [PWM].
        error: Error e (finite) [N or m].
        dt: Step [s]; no integration unless finite and > 0.
        kp, ki: Gains (finite, >= 0).
        lo, hi: Output limits [PWM], lo <= 0 <= hi (the length-limit guard sets one to 0).
        pwm_max: The mode's PWM limit, bound of the integrator term [PWM].
        dead_zone_pwm, dead_zone_band: See :func:`dead_zone_compensation`.

    Returns:
        (u, i_term, demand): the clamped output [PWM], the new integrator term,
        and the unclamped demand (to report saturation).
    """
    p_term = kp * error
    if dt > 0.0 and dt <= INF:
        candidate = i_term + ki * error * min(dt, DT_MAX_S)
        if candidate > hi:  # integrate up to the limit, never beyond (nor pull an old term in)
            i_term = min(candidate, max(i_term, hi))
        elif candidate < lo:
            i_term = max(candidate, min(i_term, lo))
        elif candidate == candidate:  # a NaN increment (inf * 0) is skipped
            i_term = candidate
    i_term = clamp(i_term, -pwm_max, pwm_max)
    demand = dead_zone_compensation(p_term + i_term, error, dead_zone_pwm, dead_zone_band)
    return clamp(demand, lo, hi), i_term, demand


def bumpless_i_term(u_last, error, kp, pwm_max, dead_zone_pwm=0.0, dead_zone_band=0.0):
    """Integrator term [PWM] that makes :func:`pi_step`'s first output equal ``u_last``.

    Exact when the needed term lies within the mode's PWM range and the dead-zone
    shift can be undone (``|u_last| > dead_zone_pwm``); otherwise the closest
    term in range (the new mode's proportional term alone then asks for more
    than full scale the other way, and the output follows it).
    """
    target = u_last
    if dead_zone_pwm > 0.0 and abs(error) > dead_zone_band and u_last != 0.0:
        if abs(u_last) > dead_zone_pwm:
            target = u_last - math.copysign(dead_zone_pwm, u_last)
        else:
            target = 0.0
    return clamp(target - kp * error, -pwm_max, pwm_max)


class MemberLoop:
    """The member's control loops and modes (MODE_HOLD, MODE_FORCE, MODE_LENGTH, MODE_PWM).

    Call :meth:`set_mode` to change mode or set point and :meth:`step` once per
    loop period. Mode changes are bumpless: the new mode's integrator is set, on
    the first step after the switch, so that this step's output equals the last
    output before it (except into HOLD, which outputs 0, and into PWM, whose
    output is its set point, and into a loop with ``k_I = 0``, which has no
    integrator to absorb the difference). The length loop's output is limited to
    ``length_pwm_max``, so bumpless transfer into it holds up to that limit.
    A change of set point within the same mode keeps the integrator. The price of
    bumpless transfer: a switch from HOLD straight to a distant force set point
    starts at PWM 0 and closes the gap at the integrator's pace (about 11 s to
    90 % with the default gains on a 0.5 s plant); start force mode at the
    measured force and ramp the set point, as the paper's 10 N/s ramps do.

    The length-limit guard: never a positive PWM at or above ``l_max``, never a
    negative PWM at or below ``l_min`` (``STATUS_LIMIT_GUARD``); the guarded
    direction counts as saturated for the anti-windup.

    Attributes:
        mode: Active mode.
        force_setpoint: Force set point [N].
        length_setpoint: Length set point [m]; None until set or until the first
            finite length measurement, which it then takes (no jump after a reboot).
        pwm_setpoint: Open-loop PWM set point.
        pwm: Last output [PWM].
        i_term: Integrator term of the active loop [PWM].
        status: Status bits of the last step (plus ``STATUS_REJECTED``, sticky
            until the next accepted command).
    """

    def __init__(
        self,
        force_kp=FORCE_KP,
        force_ki=FORCE_KI,
        length_kp=LENGTH_KP,
        length_ki=LENGTH_KI,
        length_pwm_max=LENGTH_PWM_MAX,
        length_tolerance=LENGTH_TOLERANCE_M,
        dead_zone_pwm=DEAD_ZONE_PWM,
        dead_zone_band=DEAD_ZONE_BAND_N,
        l_min=-INF,
        l_max=INF,
    ):
        self.force_kp = FORCE_KP
        self.force_ki = FORCE_KI
        self.length_kp = LENGTH_KP
        self.length_ki = LENGTH_KI
        if not self.set_gains(force_kp, force_ki, length_kp, length_ki):
            raise ValueError(
                f"gains must be finite and >= 0, got force ({force_kp!r}, "
                f"{force_ki!r}), length ({length_kp!r}, {length_ki!r})"
            )
        checks = (
            ("length_pwm_max", length_pwm_max, 0.0, 1.0),
            ("length_tolerance", length_tolerance, 0.0, INF),
            ("dead_zone_pwm", dead_zone_pwm, 0.0, 1.0),
            ("dead_zone_band", dead_zone_band, 0.0, INF),
        )
        for name, value, lo, hi in checks:
            if not (is_finite_number(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be finite in [{lo!r}, {hi!r}], got {value!r}")
        if not (as_float(l_min) < as_float(l_max)):  # +-inf allowed: no guard
            raise ValueError(f"need l_min < l_max, got {l_min!r}, {l_max!r}")
        self.length_pwm_max = float(length_pwm_max)
        self.length_tolerance = float(length_tolerance)
        self.dead_zone_pwm = float(dead_zone_pwm)
        self.dead_zone_band = float(dead_zone_band)
        self.l_min = float(l_min)
        self.l_max = float(l_max)
        self.mode = MODE_HOLD
        self.force_setpoint = 0.0
        self.length_setpoint = None
        self.pwm_setpoint = 0.0
        self.feedforward = 0.0
        self.pwm = 0.0
        self.i_term = 0.0
        self.status = 0
        self._rejected = False
        self._bumpless = False

    def set_gains(self, force_kp=None, force_ki=None, length_kp=None, length_ki=None):
        """Change gains (None keeps one); all or nothing: a non-finite or negative gain
        rejects the call (``STATUS_REJECTED``). Returns True when accepted."""
        new = (force_kp, force_ki, length_kp, length_ki)
        for gain in new:
            if gain is not None and not (is_finite_number(gain) and gain >= 0.0):
                self._reject()
                return False
        if force_kp is not None:
            self.force_kp = float(force_kp)
        if force_ki is not None:
            self.force_ki = float(force_ki)
        if length_kp is not None:
            self.length_kp = float(length_kp)
        if length_ki is not None:
            self.length_ki = float(length_ki)
        return True

    def set_mode(self, mode, setpoint=0.0, feedforward=0.0):
        """Switch to ``mode`` with ``setpoint`` (force [N], length [m] or PWM; ignored in HOLD).

        ``feedforward`` [PWM] is added to the force loop's output (the host's
        velocity feed-forward: the PWM that moves the member at the reference's
        rate), so the PI term only corrects the force; 0 in the other modes.

        Rejected (returns False, ``STATUS_REJECTED``, last valid mode and set point
        kept) if the mode is unknown, or the set point is not a finite number, or a
        PWM set point or the feed-forward lies outside [-1, 1].
        """
        if isinstance(mode, bool) or mode not in MODE_NAMES:
            self._reject()
            return False
        if not (is_finite_number(feedforward) and -1.0 <= feedforward <= 1.0):
            self._reject()
            return False
        if mode != MODE_HOLD:
            if not is_finite_number(setpoint):
                self._reject()
                return False
            setpoint = float(setpoint)
            if mode == MODE_PWM and not -1.0 <= setpoint <= 1.0:
                self._reject()
                return False
            if mode == MODE_FORCE:
                self.force_setpoint = setpoint
                self.feedforward = float(feedforward)
            elif mode == MODE_LENGTH:
                self.length_setpoint = setpoint
            else:
                self.pwm_setpoint = setpoint
        self._rejected = False
        self.status &= ~STATUS_REJECTED
        if mode != self.mode:
            self.mode = mode
            self._bumpless = True
        return True

    def _reject(self):
        self._rejected = True
        self.status |= STATUS_REJECTED

    def step(self, dt, force_n, length_m):
        """Advance one loop period and return the PWM in [-1, 1].

        Args:
            dt: Time since the previous step [s].
            force_n: Measured member force [N], positive in compression.
            length_m: Measured member length [m].
        """
        dt = as_float(dt)
        force = as_float(force_n)
        length = as_float(length_m)
        length_ok = math.isfinite(length)
        if self.length_setpoint is None and length_ok:
            self.length_setpoint = length
        status = STATUS_REJECTED if self._rejected else 0
        mode = self.mode
        u = 0.0
        if mode != MODE_HOLD:
            if not length_ok or (mode == MODE_FORCE and not math.isfinite(force)):
                status |= STATUS_SENSOR
            else:
                guard_hi = length >= self.l_max
                guard_lo = length <= self.l_min
                pwm_max = self.length_pwm_max if mode == MODE_LENGTH else 1.0
                hi = 0.0 if guard_hi else pwm_max
                lo = 0.0 if guard_lo else -pwm_max
                if mode == MODE_PWM:
                    demand = self.pwm_setpoint
                    u = clamp(demand, lo, hi)
                elif mode == MODE_FORCE:
                    u, demand = self._force_step(dt, force, lo, hi)
                else:
                    u, demand = self._length_step(dt, length, lo, hi)
                if demand > pwm_max or demand < -pwm_max:
                    status |= STATUS_SATURATED
                if (guard_hi and demand > 0.0) or (guard_lo and demand < 0.0):
                    status |= STATUS_LIMIT_GUARD
        u = clamp(u, -1.0, 1.0)
        self.pwm = u
        self.status = status
        return u

    def _force_step(self, dt, force, lo, hi):
        error = self.force_setpoint - force
        if error != error or abs(error) > ERROR_MAX:  # overflow of huge values
            error = clamp(error, -ERROR_MAX, ERROR_MAX)
        ff = self.feedforward
        if self._bumpless:
            self.i_term = 0.0
            if self.force_ki > 0.0:
                self.i_term = bumpless_i_term(
                    self.pwm - ff,
                    error,
                    self.force_kp,
                    1.0,
                    self.dead_zone_pwm,
                    self.dead_zone_band,
                )
            self._bumpless = False
            dt = 0.0  # the switch step reproduces the last output exactly
        # The PI part works inside the limits left after the feed-forward, so its
        # anti-windup still clamps at the true output limits.
        u, self.i_term, demand = pi_step(
            self.i_term,
            error,
            dt,
            self.force_kp,
            self.force_ki,
            lo - ff,
            hi - ff,
            1.0,
            self.dead_zone_pwm,
            self.dead_zone_band,
        )
        return u + ff, demand + ff

    def _length_step(self, dt, length, lo, hi):
        """Length loop: :func:`pi_step` outside the tolerance band; inside it, no
        proportional term, and the integrator is bled to zero with time constant
        LENGTH_BLEED_S, so the motor stops without dithering between counts."""
        error = self.length_setpoint - length
        if error != error or abs(error) > ERROR_MAX:
            error = clamp(error, -ERROR_MAX, ERROR_MAX)
        # The slack keeps an error of exactly one count inside despite rounding (the
        # ESP32 port of MicroPython computes in single precision).
        inside = abs(error) <= self.length_tolerance * (1.0 + 1e-3)
        if self._bumpless:
            self.i_term = 0.0
            if self.length_ki > 0.0:
                kp = 0.0 if inside else self.length_kp
                self.i_term = bumpless_i_term(self.pwm, error, kp, self.length_pwm_max)
            self._bumpless = False
            dt = 0.0
        if not inside:
            u, self.i_term, demand = pi_step(
                self.i_term, error, dt, self.length_kp, self.length_ki, lo, hi, self.length_pwm_max
            )
            return u, demand
        demand = self.i_term
        u = clamp(demand, lo, hi)
        if dt > 0.0:
            self.i_term -= self.i_term * min(dt / LENGTH_BLEED_S, 1.0)
            if abs(self.i_term) < LENGTH_BLEED_FLOOR:
                self.i_term = 0.0
        return u, demand
