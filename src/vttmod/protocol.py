"""Radio wire protocol between the host (through the master ESP32) and the member modules.

One source of truth for the firmware and the host bridge. All integers are
little-endian. A frame is at most :data:`MAX_FRAME` = 250 bytes (the ESP-NOW
payload limit)::

    offset size  field
    0      1     VERSION_BYTE: magic 0xB in the high nibble, protocol version low
    1      1     message type (MSG_*)
    2      1     robot id: frames of other robots on the channel are ignored
    3      1     sender id: HOST_ID, a module's slot 0..19, or UNJOINED_ID
    4      4     sequence number, uint32, per sender, strictly increasing
    8      n     body (layouts: the struct formats and encode_* functions below)
    8+n    8     tag: HMAC-SHA256(robot key, header || body || binding)[:8]

The *binding* is a nonce that is covered by the tag but never sent: host
frames are bound to the host's epoch nonce (new every host start), module
frames to the session nonce of the module's last welcome. HELLO, WELCOME and
STOP are unbound (see below).

Threat model
------------
Protected against: a stranger on the radio channel who does not have the
robot key. They can listen, record, replay, reorder, drop and inject frames.
They must not be able to move a member: no forged or replayed frame is
accepted as a command, gains, configuration, tare, zero or fault reset, and no
forged or replayed state reaches the host's controller.
- Forgery: every frame carries an HMAC tag under the per-robot key.
- Replay inside a session: per-sender sequence numbers, each accepted only if
  newer than the last accepted one (:class:`ReplayGuard`, no window: ESP-NOW
  does not reorder one sender's frames).
- Replay across a reboot of a module: the module forgets its last host
  sequence, so it accepts host frames only after a WELCOME that echoes the
  fresh nonce of its latest HELLO (an old welcome carries an old nonce) and
  that carries the host's current sequence number; host frames sent before
  that number are then stale.
- Replay across a restart of the host: host frames are bound to the host's
  epoch nonce, so frames of an earlier host run do not verify. Modules that
  hear nothing valid hold (watchdog) and say HELLO again.
- Replay of module frames: each WELCOME hands out a fresh session nonce, and
  the module's frames are bound to it, so once the module has answered, no
  frame of an earlier session of that module (or of the robot) verifies.
Not protected against: jamming and dropping (availability), which a stranger
can always do; the module watchdog makes that safe (members hold). Anyone
holding the key (the host, the master, the modules) is trusted.

Stop always gets through
------------------------
STOP is unbound and accepted whatever its sequence number, from a joined or
an unjoined module, so that (a) a module whose host restarted (stale epoch
nonce) still obeys it, and (b) a stop frame can be signed once in advance and
sent by any path (the master's own stop button, the host's failsafe) without
the key at hand. The host broadcasts it :data:`STOP_REPEATS` times (the master
repeats it, see ``serial_link``). A recorded stop can be replayed: that can
only stop the robot, which a stranger can do anyway by jamming.

Join handshake
--------------
1. Module (boot, or watchdog tripped): HELLO(mac, firmware, boot count,
   module nonce), the nonce fresh and random for every hello.
2. Host: WELCOME(mac, slot, module nonce, host epoch nonce, session nonce),
   sent with the host's current sequence number.
3. The module accepts the welcome only if the mac is its own and the nonce is
   that of its latest hello; from then on it accepts bound host frames newer
   than the welcome's sequence number and binds its own frames to the
   session nonce.
4. Every welcome is an *offer*: the host keeps the module's current session
   and up to :data:`MAX_OFFERS` offers per slot until the first frame under one
   of them arrives, which makes that one the session and withdraws the others.
   A hello replayed by a stranger (they are unbound, so a recorded one stays
   valid) only adds an offer that no module takes: it cuts off neither a
   working module nor one between its welcome and its first state. Beyond
   :data:`MAX_OFFERS`, the offer to the stalest hello (by boot count, then
   sequence number) is withdrawn, so a burst of recorded hellos cannot push
   out the offer to the module's latest one; a hello answered before gets its
   earlier offer again (its welcome may have been lost).

Sequence exhaustion
-------------------
Sequence numbers never wrap. A module whose numbers run out
(:attr:`ModuleLink.exhausted`) says hello again and starts over at 1 in the
new session; a host whose numbers run out starts a new epoch (a nonce derived
from the last one under the key, unpredictable to a stranger, never used
before in this run) at 1: the modules no longer verify its frames, hold, and
re-join the new epoch within the firmware's re-join time.
"""

import struct

from vttmod.auth import TAG_SIZE, ReplayGuard, Signer
from vttmod.modes import MODE_NAMES

PROTOCOL_VERSION = 1
VERSION_BYTE = 0xB0 | PROTOCOL_VERSION
MAX_FRAME = 250  # ESP-NOW payload limit [bytes]
MAX_SLOTS = 20  # ESP-NOW peer limit: at most 20 modules per master
HEADER_FORMAT = "<BBBBI"
HEADER_SIZE = 8
MAX_BODY = MAX_FRAME - HEADER_SIZE - TAG_SIZE
MAX_SEQ = 0xFFFFFFFF

HOST_ID = 0xFF  # sender id of the host
UNJOINED_ID = 0xFE  # sender id of a module before its welcome
ALL_SLOTS = 0xFF  # slot field meaning "every module"
NONCE_SIZE = 8  # bytes of a random nonce (64 bits: no birthday collision in practice)
MAC_SIZE = 6
STOP_REPEATS = 3  # copies of a stop frame broadcast by the master
MAX_OFFERS = 4  # welcomes a slot may have outstanding at once (see Join handshake)
PWM_SCALE = 32767  # PWM fraction in [-1, 1] travels as int16 pwm * PWM_SCALE
# Feed-forward extension rate of a force command travels as int16 in 0.1 mm/s: +-3.28 m/s,
# 60 times the actuator's ~5 cm/s free speed, at a resolution far below its speed noise.
# Beyond the range it is clamped; RATE_NAN carries a non-finite rate, which the module
# rejects like a non-finite set point.
RATE_UNIT = 1e-4  # [m/s] per count
RATE_NAN = -32768
INF = float("inf")
NAN = float("nan")

# Host -> module.
MSG_COMMAND = 0x01
MSG_GAINS = 0x02
MSG_TARE = 0x03
MSG_ZERO_LENGTH = 0x04
MSG_STOP = 0x05
MSG_RESET_FAULTS = 0x06
MSG_HEARTBEAT = 0x07
MSG_CONFIG = 0x08
MSG_WELCOME = 0x09
# Module -> host.
MSG_STATE = 0x41
MSG_HELLO = 0x42

HOST_MESSAGES = (
    MSG_COMMAND,
    MSG_GAINS,
    MSG_TARE,
    MSG_ZERO_LENGTH,
    MSG_STOP,
    MSG_RESET_FAULTS,
    MSG_HEARTBEAT,
    MSG_CONFIG,
    MSG_WELCOME,
)
MODULE_MESSAGES = (MSG_STATE, MSG_HELLO)
UNBOUND_MESSAGES = (MSG_HELLO, MSG_WELCOME, MSG_STOP)

# Fixed-size bodies. Fields in order; each decode_x returns the tuple encode_x takes.
_GAINS = "<BBfff"  # slot, loop (LOOP_*), kp, ki, integral limit
_TARE = "<B"  # slot
_ZERO_LENGTH = "<Bf"  # slot, length [m] that the current tooth count stands for
_STOP = "<B"  # reason (STOP_*)
_RESET_FAULTS = "<BB"  # slot, mask of STATUS_* fault bits to clear
_HEARTBEAT = "<I"  # host time [ms] mod 2**32
_CONFIG = "<BffffffH"  # slot, l_min, l_max [m], f_min, f_max [N], m/count, N/count, watchdog [ms]
_STATE = "<ifhBHII"  # counts, force [N], pwm int16, mode, status, command seq, time [ms]
_HELLO_TAIL = "<HI"  # firmware version, boot count (after the mac, before the nonce)
_COMMAND_ENTRY = "<BBfh"  # slot, mode, set point, feed-forward rate [RATE_UNIT m/s]

LOOP_FORCE = 0  # gains of the force PI (paper eq. 7)
LOOP_LENGTH = 1  # gains of the length loop
STOP_OPERATOR = 0
STOP_HOST_FAILSAFE = 1
STOP_LINK_LOST = 2


def _pack(fmt, fields):
    """``fields`` packed as ``fmt``; float32 fields through :func:`wire_float`, so a value
    beyond float32's range is an infinity (refused by the receiver), never an exception."""
    values = list(fields)
    for i in range(len(values)):
        if fmt[i + 1] == "f":
            values[i] = wire_float(values[i])
    return struct.pack(fmt, *values)


def _unpack(fmt, body):
    """Fields of a fixed-size body, or None if it has the wrong size."""
    if body is None or len(body) != struct.calcsize(fmt):
        return None
    return struct.unpack(fmt, body)


def _slot_ok(slot):
    return slot < MAX_SLOTS or slot == ALL_SLOTS


# Frames.


def seal(signer, msg_type, robot_id, sender_id, seq, body, binding=b""):
    """Header + body + tag, ready for the radio. Raises ValueError if it cannot fit."""
    if len(body) > MAX_BODY:
        raise ValueError(f"body of {len(body)} bytes exceeds the {MAX_BODY}-byte limit")
    if not 0 <= seq <= MAX_SEQ:
        raise ValueError(f"sequence number {seq!r} is not in 0..2**32-1")
    message = struct.pack(HEADER_FORMAT, VERSION_BYTE, msg_type, robot_id, sender_id, seq) + body
    return message + signer.tag(message, binding)


def parse_header(frame):
    """(msg_type, robot_id, sender_id, seq) of a frame, or None if it cannot be one.

    Checks only the shape (length, version); the tag is checked by :func:`unseal`.
    """
    try:
        if not HEADER_SIZE + TAG_SIZE <= len(frame) <= MAX_FRAME or frame[0] != VERSION_BYTE:
            return None
        version, msg_type, robot_id, sender_id, seq = struct.unpack_from(HEADER_FORMAT, frame, 0)
    except Exception:  # not bytes-like: a decoder never raises
        return None
    return msg_type, robot_id, sender_id, seq


def unseal(signer, frame, binding=b""):
    """(msg_type, robot_id, sender_id, seq, body) if the tag verifies, else None."""
    header = parse_header(frame)
    if header is None:
        return None
    message = bytes(frame[:-TAG_SIZE])
    if not signer.verify(message, bytes(frame[-TAG_SIZE:]), binding):
        return None
    return header + (message[HEADER_SIZE:],)


# Bodies, host -> module.


def encode_rate(rate):
    """int16 wire value of a feed-forward rate [m/s] (clamped; RATE_NAN if not a finite number)."""
    try:
        counts = rate / RATE_UNIT
    except (TypeError, OverflowError):  # not a number, or an int too large for a float
        return RATE_NAN
    if counts != counts or rate in (INF, -INF):
        return RATE_NAN
    if counts >= 32767:  # before rounding: a huge finite rate divides to infinity
        return 32767
    if counts <= -32767:
        return -32767
    return int(round(counts))


def wire_float(value):
    """``value`` as a float32 field carries it: a number beyond float32's range as the
    infinity of its sign, anything that is not a number as NaN. The module rejects both
    like any non-finite set point, as it rejects the value itself (the simulator hands
    its modules the value unencoded): the same command gets the same answer everywhere.
    """
    try:
        struct.pack("<f", value)
    except OverflowError:
        return INF if value > 0 else -INF
    except Exception:  # noqa: BLE001 - not a number (struct.error; MicroPython: TypeError)
        return NAN
    return value


def decode_rate(value):
    """Feed-forward rate [m/s] of an int16 wire value (NaN for RATE_NAN)."""
    return float("nan") if value == RATE_NAN else value * RATE_UNIT


def encode_command(entries):
    """Body of the batched command: ``entries`` is a list of (slot, mode, set point, rate).

    One frame carries the set points of every module of the robot, so a
    control tick costs one radio frame instead of one per module (8 bytes per
    module: 20 modules make a 177-byte frame). The set point's unit depends on
    the mode: force [N], length [m], PWM fraction [-1, 1]; ignored in hold.
    ``rate`` is the feed-forward extension rate [m/s] of force mode (0 for
    none; see :func:`encode_rate`). Non-finite set points are sent as given,
    numbers beyond float32 as infinities (:func:`wire_float`); the module
    rejects them (STATUS_REJECTED).
    """
    if len(entries) > MAX_SLOTS:
        raise ValueError(f"{len(entries)} entries; at most {MAX_SLOTS} modules")
    parts = [struct.pack("<B", len(entries))]
    seen = []
    for slot, mode, setpoint, rate in entries:
        if not 0 <= slot < MAX_SLOTS or slot in seen:
            raise ValueError(f"slot {slot!r} is repeated or not in 0..{MAX_SLOTS - 1}")
        if mode not in MODE_NAMES:
            raise ValueError(f"mode {mode!r} is not one of {sorted(MODE_NAMES)!r}")
        seen.append(slot)
        parts.append(
            struct.pack(_COMMAND_ENTRY, slot, mode, wire_float(setpoint), encode_rate(rate))
        )
    return b"".join(parts)


def decode_command(body):
    """List of (slot, mode, set point, rate) of a command body, or None if malformed."""
    entry_size = struct.calcsize(_COMMAND_ENTRY)
    if body is None or len(body) < 1:
        return None
    count = body[0]
    if count > MAX_SLOTS or len(body) != 1 + count * entry_size:
        return None
    entries = []
    seen = []
    for i in range(count):
        slot, mode, setpoint, rate = struct.unpack_from(_COMMAND_ENTRY, body, 1 + i * entry_size)
        if slot >= MAX_SLOTS or slot in seen or mode not in MODE_NAMES:
            return None
        seen.append(slot)
        entries.append((slot, mode, setpoint, decode_rate(rate)))
    return entries


def command_for_slot(entries, slot):
    """(mode, set point, rate) for ``slot`` in decoded command entries, or None if absent."""
    for entry_slot, mode, setpoint, rate in entries:
        if entry_slot == slot:
            return mode, setpoint, rate
    return None


def encode_gains(slot, loop, kp, ki, integral_limit):
    """Gains of one loop (LOOP_FORCE: u = kp e + ki integral of e, eq. 7; LOOP_LENGTH)."""
    return _pack(_GAINS, (slot, loop, kp, ki, integral_limit))


def decode_gains(body):
    fields = _unpack(_GAINS, body)
    if fields is None or not _slot_ok(fields[0]) or fields[1] not in (LOOP_FORCE, LOOP_LENGTH):
        return None
    return fields


def encode_tare(slot):
    """Zero the load cell of ``slot`` (or ALL_SLOTS) at its present reading."""
    return _pack(_TARE, (slot,))


def decode_tare(body):
    fields = _unpack(_TARE, body)
    return fields if fields is not None and _slot_ok(fields[0]) else None


def encode_zero_length(slot, length):
    """The present tooth count of ``slot`` stands for ``length`` [m]."""
    return _pack(_ZERO_LENGTH, (slot, length))


def decode_zero_length(body):
    fields = _unpack(_ZERO_LENGTH, body)
    return fields if fields is not None and _slot_ok(fields[0]) else None


def encode_stop(reason=STOP_OPERATOR):
    """Every module holds (PWM 0) at once; ``reason`` is one of STOP_*."""
    return _pack(_STOP, (reason,))


def decode_stop(body):
    return _unpack(_STOP, body)


def encode_reset_faults(slot, mask):
    """Clear the latched fault bits ``mask`` (STATUS_*) of ``slot`` or ALL_SLOTS."""
    return _pack(_RESET_FAULTS, (slot, mask))


def decode_reset_faults(body):
    fields = _unpack(_RESET_FAULTS, body)
    return fields if fields is not None and _slot_ok(fields[0]) else None


def encode_heartbeat(host_time_ms):
    """A sign of life from the host, host time [ms].

    It keeps a module from re-joining (any valid host frame does) but does not
    feed its command watchdog: only a valid command does, so a host that sends
    heartbeats and no commands sees its modules hold (PWM 0) after the
    watchdog time.
    """
    return _pack(_HEARTBEAT, (host_time_ms & 0xFFFFFFFF,))


def decode_heartbeat(body):
    return _unpack(_HEARTBEAT, body)


def encode_config(
    slot,
    length_min,
    length_max,
    force_min,
    force_max,
    metres_per_count,
    newtons_per_count,
    watchdog_ms,
):
    """Limits [m, N], calibration [m/count, N/count] and watchdog timeout [ms] of a module."""
    return _pack(
        _CONFIG,
        (
            slot,
            length_min,
            length_max,
            force_min,
            force_max,
            metres_per_count,
            newtons_per_count,
            watchdog_ms,
        ),
    )


def decode_config(body):
    fields = _unpack(_CONFIG, body)
    return fields if fields is not None and _slot_ok(fields[0]) else None


def encode_welcome(mac, slot, module_nonce, host_nonce, session_nonce):
    """Answer to a hello: the module at ``mac`` is ``slot``; nonces as in the module docstring."""
    mac, module_nonce = bytes(mac), bytes(module_nonce)
    host_nonce, session_nonce = bytes(host_nonce), bytes(session_nonce)
    if len(mac) != MAC_SIZE or not 0 <= slot < MAX_SLOTS:
        raise ValueError(f"welcome needs a {MAC_SIZE}-byte mac and a slot in 0..{MAX_SLOTS - 1}")
    for nonce in (module_nonce, host_nonce, session_nonce):
        if len(nonce) != NONCE_SIZE:
            raise ValueError(f"nonce of {len(nonce)} bytes; nonces have {NONCE_SIZE}")
    return mac + bytes([slot]) + module_nonce + host_nonce + session_nonce


def decode_welcome(body):
    if body is None or len(body) != MAC_SIZE + 1 + 3 * NONCE_SIZE:
        return None
    body = bytes(body)
    slot = body[MAC_SIZE]
    if slot >= MAX_SLOTS:
        return None
    n = MAC_SIZE + 1
    return (
        body[:MAC_SIZE],
        slot,
        body[n : n + NONCE_SIZE],
        body[n + NONCE_SIZE : n + 2 * NONCE_SIZE],
        body[n + 2 * NONCE_SIZE :],
    )


def unwrap(previous, raw, modulus=1 << 32):
    """The value congruent to ``raw`` modulo ``modulus`` nearest to ``previous``.

    Unwraps a counter that travels modulo 2**32 (a module's clock in ms wraps
    after 49.7 days), given its last unwrapped value (None: ``raw`` itself).
    """
    if previous is None:
        return raw
    half = modulus // 2
    return previous + (raw - previous + half) % modulus - half


# Bodies, module -> host.


def encode_state(length_counts, force, pwm, mode, status, command_seq, time_ms):
    """State of a module.

    ``length_counts`` tooth count (int32), ``force`` [N] (float32), ``pwm``
    fraction in [-1, 1] (sent as int16, clamped), ``mode`` MODE_*, ``status``
    OR of STATUS_*, ``command_seq`` sequence number of the last host frame the
    module accepted (for latency), ``time_ms`` module clock [ms] mod 2**32 (the
    host unwraps it, :func:`unwrap`; the firmware's clock itself never wraps).
    """
    pwm = 0.0 if pwm != pwm else max(-1.0, min(1.0, pwm))  # NaN must not read as full power
    pwm_int = int(round(pwm * PWM_SCALE))
    return _pack(
        _STATE,
        (
            length_counts,
            force,
            pwm_int,
            mode,
            status,
            command_seq & 0xFFFFFFFF,
            time_ms & 0xFFFFFFFF,
        ),
    )


def decode_state(body):
    """(length_counts, force, pwm, mode, status, command_seq, time_ms) or None."""
    fields = _unpack(_STATE, body)
    if fields is None or fields[3] not in MODE_NAMES:
        return None
    counts, force, pwm_int, mode, status, command_seq, time_ms = fields
    return counts, force, pwm_int / PWM_SCALE, mode, status, command_seq, time_ms


def encode_hello(mac, firmware_version, boot_count, nonce):
    """Announce: ``mac`` (6 bytes), firmware version (uint16), boot count, fresh nonce."""
    mac, nonce = bytes(mac), bytes(nonce)
    if len(mac) != MAC_SIZE or len(nonce) != NONCE_SIZE:
        raise ValueError(f"hello needs a {MAC_SIZE}-byte mac and a {NONCE_SIZE}-byte nonce")
    return mac + struct.pack(_HELLO_TAIL, firmware_version, boot_count & 0xFFFFFFFF) + nonce


def decode_hello(body):
    tail = struct.calcsize(_HELLO_TAIL)
    if body is None or len(body) != MAC_SIZE + tail + NONCE_SIZE:
        return None
    body = bytes(body)
    firmware_version, boot_count = struct.unpack_from(_HELLO_TAIL, body, MAC_SIZE)
    return body[:MAC_SIZE], firmware_version, boot_count, body[MAC_SIZE + tail :]


DECODERS = {
    MSG_COMMAND: decode_command,
    MSG_GAINS: decode_gains,
    MSG_TARE: decode_tare,
    MSG_ZERO_LENGTH: decode_zero_length,
    MSG_STOP: decode_stop,
    MSG_RESET_FAULTS: decode_reset_faults,
    MSG_HEARTBEAT: decode_heartbeat,
    MSG_CONFIG: decode_config,
    MSG_WELCOME: decode_welcome,
    MSG_STATE: decode_state,
    MSG_HELLO: decode_hello,
}


def decode_body(msg_type, body):
    """Decoded body of a message of ``msg_type``, or None if unknown or malformed."""
    decoder = DECODERS.get(msg_type)
    if decoder is None:
        return None
    try:
        return decoder(body)
    except Exception:  # a decoder never raises; belt and braces over the length checks
        return None


# Endpoints: sequence numbers, bindings and the join handshake in one place.


class _Link:
    """What both ends of the link share: :meth:`open` checks a frame's header (this robot,
    a message this end accepts), hands it to the end's ``_open``, and counts in
    ``rejected`` every frame that fails."""

    ACCEPTS: tuple = ()  # the message types this end opens

    def open(self, frame):
        """The end's decoded message of a valid frame (see its class), else None."""
        header = parse_header(frame)
        result = None
        if header is not None and header[1] == self.robot_id and header[0] in self.ACCEPTS:
            msg_type, _robot_id, sender_id, seq = header
            result = self._open(frame, msg_type, sender_id, seq)
        if result is None:
            self.rejected += 1
        return result


class HostLink(_Link):
    """The host's side of the radio protocol for one robot.

    ``epoch_nonce`` must be fresh and random for every host start
    (``os.urandom(NONCE_SIZE)``); ``open`` returns (msg_type, slot, seq, decoded body)
    of a valid module frame, else None: hellos come with slot UNJOINED_ID (answer them
    with :meth:`welcome`).
    """

    ACCEPTS = MODULE_MESSAGES

    def __init__(self, key, robot_id, epoch_nonce, first_seq=1):
        if len(epoch_nonce) != NONCE_SIZE:
            raise ValueError(f"epoch nonce of {len(epoch_nonce)} bytes; needs {NONCE_SIZE}")
        self.signer = Signer(key)
        self.robot_id = robot_id
        self.epoch_nonce = bytes(epoch_nonce)
        self.seq = first_seq - 1  # last sequence number used
        self.epochs = 1  # epochs of this run: a new one when the sequence numbers run out
        # slot -> (session nonce, ReplayGuard of the module's frames)
        self.sessions = {}
        # slot -> offers outstanding, each [freshness, number, module nonce, session
        # nonce, ReplayGuard] (see the module docstring's join handshake)
        self.offers = {}
        self._offers_made = 0
        self.rejected = 0  # frames that failed the checks

    def seal(self, msg_type, body):
        """A host frame with the next sequence number (a new epoch once they run out)."""
        if self.seq >= MAX_SEQ:
            self._new_epoch()
        self.seq += 1
        binding = b"" if msg_type in UNBOUND_MESSAGES else self.epoch_nonce
        return seal(self.signer, msg_type, self.robot_id, HOST_ID, self.seq, body, binding)

    def _new_epoch(self):
        # The tag under the key of the last nonce: a stranger cannot predict it, and
        # a chain of tags does not come back to a nonce of this run (TAG_SIZE bytes,
        # which is NONCE_SIZE).
        self.epoch_nonce = self.signer.tag(b"next epoch" + self.epoch_nonce)[:NONCE_SIZE]
        self.seq = 0
        self.epochs += 1

    def command(self, entries):
        return self.seal(MSG_COMMAND, encode_command(entries))

    def stop(self, reason=STOP_OPERATOR):
        """A stop frame (broadcast it STOP_REPEATS times; valid forever, see docstring)."""
        return self.seal(MSG_STOP, encode_stop(reason))

    def welcome(self, mac, slot, module_nonce, session_nonce, freshness=(0, 0)):
        """Welcome frame for a hello: offers ``slot`` a session (see the join handshake).

        ``session_nonce`` must be fresh and random for every welcome; it is not
        used when the hello (its ``module_nonce``) was answered before.
        ``freshness``: (boot count, sequence number) of the hello.
        """
        module_nonce = bytes(module_nonce)
        offers = self.offers.get(slot, [])
        earlier = [offer for offer in offers if offer[2] == module_nonce]
        if earlier:
            session_nonce = earlier[0][3]
        body = encode_welcome(mac, slot, module_nonce, self.epoch_nonce, session_nonce)
        if not earlier:
            self._offers_made += 1
            offer = [tuple(freshness), self._offers_made, module_nonce, bytes(session_nonce)]
            offers.append(offer + [ReplayGuard()])
            if len(offers) > MAX_OFFERS:
                offers.remove(min(offers))  # the stalest hello; the oldest offer of equals
            self.offers[slot] = offers
        return self.seal(MSG_WELCOME, body)

    def _open(self, frame, msg_type, sender_id, seq):
        if msg_type == MSG_HELLO:
            opened = unseal(self.signer, frame)
            body = None if opened is None else decode_body(msg_type, opened[4])
            return None if body is None else (msg_type, UNJOINED_ID, seq, body)
        session = self.sessions.get(sender_id)
        opened = None if session is None else unseal(self.signer, frame, session[0])
        offer = None
        if opened is None:
            for offer in self.offers.get(sender_id, ()):
                opened = unseal(self.signer, frame, offer[3])
                if opened is not None:
                    session = (offer[3], offer[4])
                    break
        if opened is None:
            return None
        body = decode_body(msg_type, opened[4])
        if body is None or not session[1].accept(seq):
            return None
        if offer is not None:  # the module took this offer: the others are void
            self.sessions[sender_id] = session
            del self.offers[sender_id]
        return msg_type, sender_id, seq, body


class ModuleLink(_Link):
    """A member module's side of the radio protocol.

    Usage: ``hello(...)`` at boot and whenever the watchdog trips, repeated at
    most every ~200 ms until welcomed (each hello has a new nonce, so a welcome
    to an older one is refused); feed every received frame to ``open``;
    ``seal``/``state`` frames to send once joined. ``open`` returns (msg_type, seq,
    decoded body) of a host frame this module must obey, else None.
    """

    ACCEPTS = HOST_MESSAGES

    def __init__(self, key, robot_id, mac):
        self.signer = Signer(key)
        self.robot_id = robot_id
        self.mac = bytes(mac)
        self.seq = 0  # last sequence number used (restarts at boot: sessions make it safe)
        self.slot = UNJOINED_ID
        self.host_nonce = None  # epoch nonce of the host that welcomed us
        self.session_nonce = None
        self.host_guard = ReplayGuard()
        self.pending_nonce = None  # nonce of our latest hello
        self.rejected = 0

    @property
    def joined(self):
        return self.session_nonce is not None

    @property
    def exhausted(self):
        """True once the sequence numbers are all but used up: say hello (they start
        over in the new session) instead of sealing another frame."""
        return self.seq >= MAX_SEQ - 1

    def hello(self, firmware_version, boot_count, nonce):
        """A hello frame; ``nonce`` must be fresh and random (8 bytes) for every call.

        Leaves the session: until the answering welcome, only stops are accepted.
        The sequence numbers start over if they were exhausted: no frame of the
        session left behind verifies in the next one.
        """
        if self.exhausted:
            self.seq = 0
        self.pending_nonce = bytes(nonce)
        self.session_nonce = None
        self.host_nonce = None
        self.slot = UNJOINED_ID
        return self._seal(
            MSG_HELLO, encode_hello(self.mac, firmware_version, boot_count, nonce), UNJOINED_ID, b""
        )

    def _seal(self, msg_type, body, sender_id, binding):
        self.seq += 1
        return seal(self.signer, msg_type, self.robot_id, sender_id, self.seq, body, binding)

    def seal(self, msg_type, body):
        """A module frame bound to the current session; ValueError before the welcome."""
        if not self.joined:
            raise ValueError("not joined: send a hello and wait for the welcome first")
        return self._seal(msg_type, body, self.slot, self.session_nonce)

    def state(self, length_counts, force, pwm, mode, status, time_ms):
        return self.seal(
            MSG_STATE,
            encode_state(length_counts, force, pwm, mode, status, self.host_guard.last, time_ms),
        )

    def _open(self, frame, msg_type, sender_id, seq):
        if sender_id != HOST_ID:
            return None
        if msg_type in UNBOUND_MESSAGES:
            opened = unseal(self.signer, frame)
        elif self.joined and seq > self.host_guard.last:  # stale: refused before the tag
            opened = unseal(self.signer, frame, self.host_nonce)
        else:
            return None
        if opened is None:
            return None
        body = decode_body(msg_type, opened[4])
        if body is None:
            return None
        if msg_type == MSG_STOP:
            return msg_type, seq, body  # obeyed whatever its sequence number
        if msg_type == MSG_WELCOME:
            return self._join(seq, body)
        if not self.host_guard.accept(seq):
            return None
        return msg_type, seq, body

    def _join(self, seq, body):
        mac, slot, module_nonce, host_nonce, session_nonce = body
        if mac != self.mac or self.pending_nonce is None or module_nonce != self.pending_nonce:
            return None  # someone else's welcome, or an old one replayed
        self.pending_nonce = None  # one welcome per hello
        self.slot = slot
        self.host_nonce = host_nonce
        self.session_nonce = session_nonce
        self.host_guard.reset(seq)
        return MSG_WELCOME, seq, body
