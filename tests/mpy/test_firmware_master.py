"""Master firmware on stand-in hardware, under MicroPython and CPython."""

import espnow
import machine
from firmware_rig import KEY, MODULE_MAC, ROBOT, master_rig

from vttfw.hw import MAX_PEERS
from vttfw.master import FRAMES_PER_POLL, HOST_SILENCE_MS, STATS_PERIOD_MS, STOP_RESEND_MS
from vttmod import protocol as p
from vttmod import serial_link as s


def host_frames(serial):
    return [
        s.decode_serial_message(payload)
        for payload in s.SerialDecoder().feed(bytes(serial.written))
    ]


def test_radio_tx_is_sent_repeat_times_and_garbage_before_it_is_skipped():
    master, board, serial, t = master_rig()
    host = p.HostLink(KEY, ROBOT, b"epoch-01")
    frame = host.command([(0, 0, 0.0, 0.0)])
    serial.incoming.extend(b"\x13\x37garbage\x00\x05\x05\x05")  # noise and a broken frame
    serial.incoming.extend(s.encode_serial_frame(s.encode_radio_tx(MODULE_MAC, frame, 2)))
    master.poll()
    assert [(to, sent) for _sender, to, sent in espnow.sent] == [(MODULE_MAC, frame)] * 2
    assert master.decoder.good == 1 and master.decoder.bad_crc == 2  # both pieces of noise


def test_radio_frames_go_to_the_host_and_only_the_host_makes_peers():
    master, board, serial, t = master_rig()
    module = p.ModuleLink(KEY, ROBOT, MODULE_MAC)
    hello = module.hello(1, 1, b"12345678")
    board.radio.espnow.deliver(MODULE_MAC, hello)
    board.radio.espnow.deliver(MODULE_MAC, b"not a frame")
    master.poll()
    assert [m for m in host_frames(serial) if m[0] == s.SER_RADIO_RX] == [
        (s.SER_RADIO_RX, (MODULE_MAC, 0, hello))
    ]
    assert board.radio.peers == []  # a hello proves nothing: the master cannot check it
    assert master.counters["radio_rx_dropped"] == 1


def test_a_flood_of_spoofed_hellos_adds_no_peer_and_each_poll_relays_a_bounded_number():
    master, board, serial, t = master_rig()
    table = [bytes([2, 0, 0, 0, 0, i]) for i in range(3)]
    serial.incoming.extend(s.encode_serial_frame(s.encode_peers(table)))
    master.poll()
    forged = p.ModuleLink(b"no key of ours", ROBOT, MODULE_MAC).hello(1, 1, b"12345678")
    for i in range(2000):
        board.radio.espnow.deliver(bytes([0x0A, 0, 0, 0, i >> 8, i & 0xFF]), forged)
    relayed = master.counters["radio_rx"]
    master.poll()
    assert master.counters["radio_rx"] - relayed == FRAMES_PER_POLL
    while board.radio.espnow.inbox:
        master.poll()
    assert board.radio.peers == table
    for i in range(3 * MAX_PEERS):  # the host asks for many unicast peers: the table is bounded
        board.radio.send(bytes([0x0B, 0, 0, 0, 0, i]), b"x")
    assert len(board.radio.peers) == MAX_PEERS


def test_an_exception_inside_a_poll_is_counted_and_the_failsafe_stop_still_runs():
    master, board, serial, t = master_rig()
    stop = p.HostLink(KEY, ROBOT, b"epoch-01").stop(p.STOP_HOST_FAILSAFE)
    serial.incoming.extend(s.encode_serial_frame(s.encode_arm_stop(stop)))
    master.poll()

    def broken():
        raise OSError("radio driver failed")

    board.radio.recv = broken
    t[0] = HOST_SILENCE_MS
    master.poll()  # raises nothing
    assert master.faults == 1
    del board.radio.recv
    master.poll()
    assert [frame for _s, _to, frame in espnow.sent][-p.STOP_REPEATS :] == [stop] * p.STOP_REPEATS


def test_armed_stop_is_broadcast_when_the_host_goes_silent_and_repeated_while_it_is():
    master, board, serial, t = master_rig()
    stop = p.HostLink(KEY, ROBOT, b"epoch-01").stop(p.STOP_HOST_FAILSAFE)
    serial.incoming.extend(s.encode_serial_frame(s.encode_arm_stop(stop)))
    master.poll()
    t[0] = HOST_SILENCE_MS - 1
    master.poll()
    assert espnow.sent == []
    t[0] = HOST_SILENCE_MS
    master.poll()
    assert [(to, frame) for _s, to, frame in espnow.sent] == [
        (s.BROADCAST_MAC, stop)
    ] * p.STOP_REPEATS
    t[0] += STOP_RESEND_MS
    master.poll()
    assert len(espnow.sent) == 2 * p.STOP_REPEATS


def test_stop_button_broadcasts_the_armed_stop():
    master, board, serial, t = master_rig()
    stop = p.HostLink(KEY, ROBOT, b"epoch-01").stop(p.STOP_OPERATOR)
    serial.incoming.extend(s.encode_serial_frame(s.encode_arm_stop(stop)))
    master.poll()
    machine.Pin(0).level = 0  # pressed
    t[0] = 1
    master.poll()
    assert len(espnow.sent) == p.STOP_REPEATS
    assert master.stops_sent == 1


def test_link_statistics_reach_the_host_at_boot_and_every_second_with_the_setup_state():
    master, board, serial, t = master_rig()
    serial.incoming.extend(b"\x00\x01\x02\x00")  # one bad frame
    master.poll()
    t[0] = STATS_PERIOD_MS - 1
    serial.incoming.extend(s.encode_serial_frame(s.encode_peers([MODULE_MAC])))
    stop = p.HostLink(KEY, ROBOT, b"epoch-01").stop(p.STOP_HOST_FAILSAFE)
    serial.incoming.extend(s.encode_serial_frame(s.encode_arm_stop(stop)))
    master.poll()
    t[0] = STATS_PERIOD_MS
    master.poll()
    stats = [fields for kind, fields in host_frames(serial) if kind == s.SER_LINK_STATS]
    assert len(stats) == 2  # at boot (a reset master says so at once) and a second later
    boot, later = [{n: f[i] for i, n in enumerate(s.LINK_STATS_FIELDS)} for f in stats]
    assert boot["uptime_ms"] == 0 and boot["peers"] == 0 and boot["stop_armed"] == 0
    assert later["serial_bad_crc"] == 1 and later["uptime_ms"] == STATS_PERIOD_MS
    assert later["peers"] == 1 and later["stop_armed"] == 1


def test_peer_table_from_the_host_is_installed():
    master, board, serial, t = master_rig()
    macs = [bytes([2, 0, 0, 0, 0, i]) for i in range(4)]
    serial.incoming.extend(s.encode_serial_frame(s.encode_peers(macs)))
    master.poll()
    assert board.radio.peers == macs
    serial.incoming.extend(s.encode_serial_frame(s.encode_peers(macs[2:])))
    master.poll()
    assert board.radio.peers == macs[2:]  # replaced, not added to
