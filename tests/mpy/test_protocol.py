"""Wire protocol under MicroPython (and CPython): round trips, sizes, tags, replays, COBS/CRC.

Plain functions and asserts only: run by tools/micropython/run.mjs and by
tests/test_micropython.py.
"""

import struct

from vttmod import protocol as p
from vttmod.auth import ReplayGuard, Signer, hmac_sha256, tags_equal
from vttmod.modes import MODE_FORCE, MODE_HOLD, MODE_LENGTH, MODE_PWM, STATUS_WATCHDOG
from vttmod.serial_link import (
    LINK_STATS_FIELDS,
    SER_ARM_STOP,
    SER_LINK_STATS,
    SER_PEERS,
    SER_RADIO_RX,
    SER_RADIO_TX,
    SerialDecoder,
    cobs_decode,
    cobs_encode,
    crc16_ccitt,
    decode_serial_message,
    encode_arm_stop,
    encode_link_stats,
    encode_peers,
    encode_radio_rx,
    encode_radio_tx,
    encode_serial_frame,
)

KEY = b"robot key for the tests, 32 byte"
OTHER_KEY = b"some other robot's key"
ROBOT = 7
MAC = b"\x24\x0a\xc4\x01\x02\x03"
EPOCH = b"EPOCHnon"
F32 = 1e-6  # relative rounding of float32


def close(a, b):
    return abs(a - b) <= F32 * max(1.0, abs(a), abs(b))


def joined_pair(slot=3):
    """A host and a module after the hello/welcome handshake, and the welcome's seq."""
    host = p.HostLink(KEY, ROBOT, EPOCH)
    module = p.ModuleLink(KEY, ROBOT, MAC)
    hello = host.open(module.hello(0x0102, 5, b"nonce-01"))
    mac, firmware, boot_count, nonce = hello[3]
    welcome = host.welcome(mac, slot, nonce, b"session1")
    opened = module.open(welcome)
    assert opened is not None and opened[0] == p.MSG_WELCOME
    return host, module


# HMAC-SHA256 against RFC 4231 test vectors (an independent source).


def test_hmac_matches_rfc4231_case_1():
    tag = hmac_sha256(b"\x0b" * 20, b"Hi There")
    assert tag == bytes.fromhex("b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7")


def test_hmac_matches_rfc4231_case_2():
    tag = hmac_sha256(b"Jefe", b"what do ya want for nothing?")
    assert tag == bytes.fromhex("5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843")


def test_hmac_hashes_keys_longer_than_a_block_rfc4231_case_6():
    tag = hmac_sha256(b"\xaa" * 131, b"Test Using Larger Than Block-Size Key - Hash Key First")
    assert tag == bytes.fromhex("60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54")


def test_truncated_tag_is_the_prefix_of_the_full_hmac():
    signer = Signer(KEY)
    assert signer.tag(b"abc", b"def") == hmac_sha256(KEY, b"abcdef")[:8]


def test_tags_equal_compares_every_byte_and_length():
    assert tags_equal(b"abcdefgh", b"abcdefgh")
    assert not tags_equal(b"abcdefgh", b"abcdefgx")
    assert not tags_equal(b"xbcdefgh", b"abcdefgh")
    assert not tags_equal(b"abcdefg", b"abcdefgh")


# Every message round-trips and fits.


def test_command_for_twenty_modules_round_trips_and_fits_one_frame():
    modes = (MODE_HOLD, MODE_FORCE, MODE_LENGTH, MODE_PWM)
    entries = [
        (slot, modes[slot % 4], 0.5 * slot - 3.25, 0.0125 * (slot - 7))
        for slot in range(p.MAX_SLOTS)
    ]
    signer = Signer(KEY)
    frame = p.seal(signer, p.MSG_COMMAND, ROBOT, p.HOST_ID, 42, p.encode_command(entries))
    assert len(frame) <= p.MAX_FRAME
    msg_type, robot, sender, seq, body = p.unseal(signer, frame)
    assert (msg_type, robot, sender, seq) == (p.MSG_COMMAND, ROBOT, p.HOST_ID, 42)
    decoded = p.decode_command(body)
    assert [entry[:3] for entry in decoded] == [entry[:3] for entry in entries]  # exact float32
    assert all(abs(decoded[i][3] - entries[i][3]) <= 0.5 * p.RATE_UNIT for i in range(20))
    assert p.command_for_slot(entries, 5) == (MODE_FORCE, -0.75, 0.0125 * -2)
    assert p.command_for_slot(entries[:3], 5) is None


def test_feed_forward_rate_is_clamped_to_int16_and_non_finite_stays_non_finite():
    assert p.decode_rate(p.encode_rate(0.0501)) == 501 * p.RATE_UNIT
    assert p.decode_rate(p.encode_rate(-100.0)) == -32767 * p.RATE_UNIT
    for bad in (float("nan"), float("inf"), float("-inf")):
        rate = p.decode_rate(p.encode_rate(bad))
        assert rate != rate
    body = p.encode_command([(0, MODE_FORCE, 10.0, float("nan"))])
    assert p.decode_command(body)[0][3] != p.decode_command(body)[0][3]


def test_fixed_size_messages_round_trip():
    cases = [
        (p.encode_gains, p.decode_gains, (2, p.LOOP_FORCE, 0.25, 1.5, 80.0)),
        (p.encode_tare, p.decode_tare, (p.ALL_SLOTS,)),
        (p.encode_zero_length, p.decode_zero_length, (4, 0.75)),
        (p.encode_stop, p.decode_stop, (p.STOP_HOST_FAILSAFE,)),
        (p.encode_reset_faults, p.decode_reset_faults, (19, 7)),
        (p.encode_heartbeat, p.decode_heartbeat, (123456789,)),
        (p.encode_config, p.decode_config, (1, 0.5, 2.5, -150.0, 250.0, 2.0**-13, 0.0625, 200)),
    ]
    for encode, decode, fields in cases:
        body = encode(*fields)
        assert p.HEADER_SIZE + len(body) + 8 <= p.MAX_FRAME
        assert decode(body) == fields, (fields, decode(body))
        assert decode(body + b"\x00") is None
        assert decode(body[:-1]) is None


def test_state_round_trips_with_float32_force_and_scaled_pwm():
    body = p.encode_state(-123456, 61.3, -0.5, MODE_FORCE, STATUS_WATCHDOG, 99, 2**32 + 5)
    counts, force, pwm, mode, status, command_seq, time_ms = p.decode_state(body)
    assert (counts, mode, status, command_seq, time_ms) == (
        -123456,
        MODE_FORCE,
        STATUS_WATCHDOG,
        99,
        5,
    )
    assert close(force, 61.3)
    assert abs(pwm + 0.5) <= 1.0 / p.PWM_SCALE
    assert abs(p.decode_state(p.encode_state(0, 0.0, 7.0, 0, 0, 0, 0))[2] - 1.0) < 1e-9


def test_hello_and_welcome_round_trip():
    body = p.encode_hello(MAC, 0x0203, 17, b"12345678")
    assert p.decode_hello(body) == (MAC, 0x0203, 17, b"12345678")
    body = p.encode_welcome(MAC, 11, b"12345678", b"hostnonc", b"sessionn")
    assert p.decode_welcome(body) == (MAC, 11, b"12345678", b"hostnonc", b"sessionn")


def test_decoders_return_none_on_malformed_bodies():
    assert p.decode_command(b"") is None
    assert p.decode_command(b"\x01\x00\x01") is None  # entry cut short
    assert p.decode_command(struct.pack("<BBBfh", 1, 25, 1, 0.0, 0)) is None  # slot too high
    assert p.decode_command(struct.pack("<BBBfh", 1, 0, 9, 0.0, 0)) is None  # unknown mode
    assert p.decode_command(struct.pack("<BBBf", 1, 0, 1, 0.0)) is None  # entry without its rate
    two = struct.pack("<BBBfhBBfh", 2, 3, 1, 0.0, 0, 3, 1, 0.0, 0)
    assert p.decode_command(two) is None  # slot repeated
    assert p.decode_tare(b"\x30") is None
    assert p.decode_gains(struct.pack("<BBfff", 0, 9, 1.0, 1.0, 1.0)) is None
    assert p.decode_body(0x77, b"") is None
    assert p.decode_body(p.MSG_STATE, None) is None


def test_largest_body_fits_and_one_more_byte_is_refused():
    signer = Signer(KEY)
    frame = p.seal(signer, p.MSG_CONFIG, ROBOT, p.HOST_ID, 1, bytes(p.MAX_BODY))
    assert len(frame) == p.MAX_FRAME
    try:
        p.seal(signer, p.MSG_CONFIG, ROBOT, p.HOST_ID, 1, bytes(p.MAX_BODY + 1))
    except ValueError:
        pass
    else:
        raise AssertionError("a 251-byte frame was sealed")


# Authentication and replay.


def test_wrong_key_and_flipped_bits_are_rejected():
    signer = Signer(KEY)
    frame = p.seal(signer, p.MSG_TARE, ROBOT, p.HOST_ID, 9, p.encode_tare(1))
    assert p.unseal(signer, frame) is not None
    assert p.unseal(Signer(OTHER_KEY), frame) is None
    assert p.unseal(signer, frame, b"binding!") is None
    for i in range(len(frame)):
        flipped = bytearray(frame)
        flipped[i] ^= 0x10
        assert p.unseal(signer, bytes(flipped)) is None, i


def test_module_obeys_fresh_commands_and_rejects_replays():
    host, module = joined_pair()
    first = host.command([(3, MODE_FORCE, 30.0, 0.0)])
    second = host.command([(3, MODE_FORCE, 31.0, 0.0)])
    assert module.open(first)[2] == [(3, MODE_FORCE, 30.0, 0.0)]
    assert module.open(first) is None  # replayed
    assert module.open(second) is not None
    assert module.open(first) is None  # stale
    assert module.rejected == 2


def test_host_accepts_fresh_states_and_rejects_replays():
    host, module = joined_pair(slot=3)
    frame = module.state(100, 12.5, 0.25, MODE_FORCE, 0, 1234)
    msg_type, slot, seq, fields = host.open(frame)
    assert (msg_type, slot) == (p.MSG_STATE, 3)
    assert fields[0] == 100 and fields[5] == host.seq  # echoes the welcome's sequence number
    assert host.open(frame) is None


def test_rebooted_module_rejects_frames_from_before_its_reboot():
    host, module = joined_pair()
    old_command = host.command([(3, MODE_PWM, 1.0, 0.0)])
    old_welcome = host.welcome(MAC, 3, b"nonce-01", b"session2")
    rebooted = p.ModuleLink(KEY, ROBOT, MAC)  # forgot everything
    assert rebooted.open(old_command) is None  # not joined yet
    hello = host.open(rebooted.hello(0x0102, 6, b"nonce-02"))
    assert rebooted.open(old_welcome) is None  # echoes the old nonce
    welcome = host.welcome(MAC, 3, hello[3][3], b"session3")
    assert rebooted.open(welcome) is not None
    assert rebooted.open(old_command) is None  # older than the welcome
    assert rebooted.open(welcome) is None  # one welcome per hello
    assert rebooted.open(host.command([(3, MODE_HOLD, 0.0, 0.0)])) is not None


def test_states_of_an_earlier_session_are_rejected_after_rejoin():
    host, module = joined_pair(slot=3)
    assert host.open(module.state(1, 0.0, 0.0, MODE_HOLD, 0, 1)) is not None
    never_delivered = module.state(2, 0.0, 0.0, MODE_PWM, 0, 2)  # recorded by a stranger
    rebooted = p.ModuleLink(KEY, ROBOT, MAC)
    hello = host.open(rebooted.hello(0x0102, 6, b"nonce-02"))
    rebooted.open(host.welcome(MAC, 3, hello[3][3], b"session9"))
    assert host.open(rebooted.state(3, 0.0, 0.0, MODE_HOLD, 0, 3)) is not None
    assert host.open(never_delivered) is None  # bound to the old session nonce


def test_frames_of_an_earlier_host_run_are_rejected():
    host, module = joined_pair()
    restarted = p.HostLink(KEY, ROBOT, b"newepoch", first_seq=10**6)
    assert module.open(restarted.command([(3, MODE_FORCE, 5.0, 0.0)])) is None


def test_stop_is_obeyed_unjoined_replayed_and_from_a_restarted_host():
    host, module = joined_pair()
    stop = host.stop(p.STOP_OPERATOR)
    assert module.open(host.command([(3, MODE_FORCE, 5.0, 0.0)])) is not None
    for _ in range(p.STOP_REPEATS):
        assert module.open(stop)[0] == p.MSG_STOP
    unjoined = p.ModuleLink(KEY, ROBOT, b"\x01\x02\x03\x04\x05\x06")
    assert unjoined.open(stop) is not None
    restarted = p.HostLink(KEY, ROBOT, b"newepoch")
    assert module.open(restarted.stop(p.STOP_HOST_FAILSAFE)) is not None
    assert (
        module.open(p.seal(Signer(OTHER_KEY), p.MSG_STOP, ROBOT, p.HOST_ID, 1, p.encode_stop()))
        is None
    )


def test_frames_for_other_robots_or_from_modules_are_ignored():
    host, module = joined_pair()
    other_robot = p.HostLink(KEY, ROBOT + 1, EPOCH)
    assert module.open(other_robot.stop()) is None
    signer = Signer(KEY)
    forged_sender = p.seal(
        signer,
        p.MSG_COMMAND,
        ROBOT,
        3,
        host.seq + 1,
        p.encode_command([(3, MODE_PWM, 1.0, 0.0)]),
        EPOCH,
    )
    assert module.open(forged_sender) is None
    assert host.open(host.command([(3, MODE_PWM, 1.0, 0.0)])) is None  # host frames to host


def test_replay_guard_accepts_only_newer_sequence_numbers():
    guard = ReplayGuard()
    assert guard.accept(0) and guard.accept(5) and not guard.accept(5) and not guard.accept(4)
    assert guard.accept(2**32 - 1) and guard.rejected == 2


# Serial link.


def test_crc16_ccitt_check_value():
    assert crc16_ccitt(b"123456789") == 0x29B1


def test_cobs_round_trips_and_removes_zeros():
    for data in (
        b"",
        b"\x00",
        b"\x00\x00",
        b"\x11\x00\x22",
        bytes(range(256)) * 2,
        b"\x01" * 254,
        b"\x01" * 255,
        b"\x01" * 253 + b"\x00",
    ):
        encoded = cobs_encode(data)
        assert 0 not in encoded
        assert cobs_decode(encoded) == data
    assert cobs_decode(b"\x05\x01") is None  # block runs past the end
    assert cobs_decode(b"\x02\x00") is None  # zero inside


def test_serial_decoder_splits_resyncs_and_counts():
    frames = [b"\x01", bytes(range(200)), bytes(258)]
    stream = b"\x13\x37garbage" + b"".join([encode_serial_frame(f) for f in frames])
    decoder = SerialDecoder()
    received = []
    for i in range(0, len(stream), 7):  # in arbitrary pieces
        received.extend(decoder.feed(stream[i : i + 7]))
    assert received == frames
    assert decoder.good == 3 and decoder.bad_crc == 1 and decoder.garbage == 9


def test_serial_decoder_drops_bad_crc_and_oversize_then_recovers():
    good = encode_serial_frame(b"payload")
    bad = bytearray(good)
    bad[2] ^= 0x01
    decoder = SerialDecoder()
    assert decoder.feed(bytes(bad) + b"\x01" * 1000 + b"\x00" + good) == [b"payload"]
    assert (decoder.good, decoder.bad_crc, decoder.oversize) == (1, 1, 1)
    assert len(decoder._buffer) == 0


def test_master_messages_round_trip():
    frame = p.HostLink(KEY, ROBOT, EPOCH).stop()
    macs = [bytes([i] * 6) for i in range(20)]
    counters = tuple(range(1, len(LINK_STATS_FIELDS) + 1))
    assert decode_serial_message(encode_radio_tx(MAC, frame, 3)) == (SER_RADIO_TX, (MAC, 3, frame))
    assert decode_serial_message(encode_radio_rx(MAC, -67, frame)) == (
        SER_RADIO_RX,
        (MAC, -67, frame),
    )
    assert decode_serial_message(encode_peers(macs)) == (SER_PEERS, macs)
    assert decode_serial_message(encode_arm_stop(frame)) == (SER_ARM_STOP, (frame,))
    assert decode_serial_message(encode_link_stats(counters)) == (SER_LINK_STATS, counters)
    assert decode_serial_message(b"") is None
    assert decode_serial_message(b"\x09abc") is None
    assert decode_serial_message(encode_peers(macs)[:-1]) is None
    assert len(encode_serial_frame(encode_radio_rx(MAC, 0, bytes(p.MAX_FRAME)))) < 270


def raises_value_error(call, *args):
    try:
        call(*args)
    except ValueError as exc:
        return str(exc)
    raise AssertionError(f"no ValueError from {call!r}{args!r}")


def test_encoders_refuse_bad_input_naming_the_value():
    assert "21 entries" in raises_value_error(p.encode_command, [(0, 0, 0.0, 0.0)] * 21)
    assert "slot 3" in raises_value_error(p.encode_command, [(3, 0, 0.0, 0.0), (3, 0, 0.0, 0.0)])
    assert "mode 9" in raises_value_error(p.encode_command, [(0, 9, 0.0, 0.0)])
    assert "nonce of 3 bytes" in raises_value_error(p.encode_welcome, MAC, 1, b"abc", EPOCH, EPOCH)
    assert "repeat 0" in raises_value_error(encode_radio_tx, MAC, b"x", 0)
    assert "7 counters" in raises_value_error(encode_link_stats, (0,) * 7)
    assert "sequence number" in raises_value_error(
        p.seal, Signer(KEY), p.MSG_TARE, ROBOT, p.HOST_ID, 2**32, b"\x00"
    )


def test_a_replayed_hello_does_not_cut_off_a_working_module():
    recorded_hello = p.ModuleLink(KEY, ROBOT, MAC).hello(0x0102, 4, b"nonce-00")
    host, module = joined_pair(slot=3)
    assert host.open(module.state(1, 0.0, 0.0, MODE_HOLD, 0, 1)) is not None
    hello = host.open(recorded_hello)  # replayed by a stranger: the host offers a new session
    host.welcome(MAC, 3, hello[3][3], b"sessionX")
    assert host.open(module.state(2, 0.0, 0.0, MODE_HOLD, 0, 2)) is not None


def recorded_hellos(count):
    """Hellos of earlier boots of the module at MAC, as a stranger recorded them."""
    old = p.ModuleLink(KEY, ROBOT, MAC)
    return [old.hello(0x0102, boot, b"old-%04d" % boot) for boot in range(1, count + 1)]


def answer(host, frame, session):
    """The host's welcome to a hello frame, as the bridge sends it."""
    msg_type, _slot, seq, (mac, _firmware, boots, nonce) = host.open(frame)
    assert msg_type == p.MSG_HELLO
    return host.welcome(mac, 3, nonce, session, freshness=(boots, seq))


def test_hellos_replayed_between_the_welcome_and_the_first_state_do_not_cut_the_module_off():
    for replays in (1, p.MAX_OFFERS, 3 * p.MAX_OFFERS):
        host = p.HostLink(KEY, ROBOT, EPOCH)
        module = p.ModuleLink(KEY, ROBOT, MAC)
        hello = module.hello(0x0102, 50, b"nonce-50")
        welcome = answer(host, hello, b"session1")
        for i, old in enumerate(recorded_hellos(replays)):  # in the join window
            answer(host, old, b"replay%02d" % i)
        answer(host, hello, b"unused!!")  # the module's own hello again: same offer
        assert module.open(welcome) is not None
        assert host.open(module.state(1, 0.0, 0.0, MODE_HOLD, 0, 1)) is not None, replays
        assert host.open(module.state(2, 0.0, 0.0, MODE_HOLD, 0, 2)) is not None
        assert 3 not in host.offers  # the session is taken: the replays' offers are void


def test_a_module_whose_sequence_numbers_run_out_rejoins_and_starts_over():
    host, module = joined_pair(slot=3)
    module.seq = p.MAX_SEQ - 2
    assert host.open(module.state(1, 0.0, 0.0, MODE_HOLD, 0, 1)) is not None
    assert module.exhausted
    hello = module.hello(0x0102, 5, b"nonce-02")
    assert p.parse_header(hello)[3] == 1  # starts over
    assert module.open(answer(host, hello, b"session2")) is not None
    opened = host.open(module.state(2, 0.0, 0.0, MODE_HOLD, 0, 2))
    assert opened is not None and opened[2] == 2


def test_a_host_whose_sequence_numbers_run_out_starts_a_new_epoch_the_modules_rejoin():
    host, module = joined_pair(slot=3)
    host.seq = p.MAX_SEQ - 1
    assert module.open(host.command([(3, MODE_PWM, 0.5, 0.0)])) is not None
    epoch = host.epoch_nonce
    frame = host.command([(3, MODE_PWM, 0.4, 0.0)])  # no exception: a new epoch
    assert p.parse_header(frame)[3] == 1 and host.epoch_nonce != epoch and host.epochs == 2
    assert module.open(frame) is None  # bound to the new epoch: the module holds, then rejoins
    assert module.open(host.stop()) is not None  # stops still get through
    hello = module.hello(0x0102, 5, b"nonce-02")
    assert module.open(answer(host, hello, b"session2")) is not None
    assert module.open(host.command([(3, MODE_PWM, 0.25, 0.0)]))[2] == [(3, MODE_PWM, 0.25, 0.0)]


def test_set_points_beyond_float32_travel_as_infinities_and_bad_rates_as_nan():
    body = p.encode_command(
        [(0, MODE_FORCE, 1e39, 1e308), (1, MODE_LENGTH, -1e300, -1e308), (2, MODE_PWM, None, "x")]
    )
    entries = p.decode_command(body)
    assert entries[0][2] == float("inf") and entries[1][2] == float("-inf")
    assert entries[2][2] != entries[2][2] and entries[2][3] != entries[2][3]  # NaN
    assert close(entries[0][3], 32767 * p.RATE_UNIT) and close(entries[1][3], -32767 * p.RATE_UNIT)
    assert p.encode_rate(float("inf")) == p.RATE_NAN and p.encode_rate(0.5) == 5000


def test_nan_pwm_is_reported_as_zero():
    assert p.decode_state(p.encode_state(0, 0.0, float("nan"), 0, 0, 0, 0))[2] == 0.0


def test_the_module_clock_is_unwrapped_across_its_32_bit_wrap():
    wrap = 1 << 32
    assert p.unwrap(None, 5) == 5
    assert p.unwrap(wrap - 10, 3) == wrap + 3  # forward across the wrap
    assert p.unwrap(wrap + 3, wrap - 10) == wrap - 10  # a late frame from before it
    assert p.unwrap(5 * wrap + 100, 90) == 5 * wrap + 90  # backwards a little
    t = None
    for raw in [0, 2**31 - 1, wrap - 2, 5, 2**31, wrap - 1, 7]:  # steps under half the range
        t = p.unwrap(t, raw)
    assert t == 2 * wrap + 7
