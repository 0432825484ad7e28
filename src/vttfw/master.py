"""The master ESP32's program: serial (host) <-> ESP-NOW (modules) relay.

Runs on the master (``vttfw.main``) and, unchanged, in the emulator.
MicroPython-compatible. It holds no key: it relays frames it cannot read, and
the stop frame it sends on its own was signed by the host in advance.

One :meth:`MasterFirmware.poll`:

- serial bytes through :class:`vttmod.serial_link.SerialDecoder` (garbage,
  bad CRCs and oversize frames are counted and dropped; the next good frame
  gets through): RADIO_TX is sent ``repeat`` times to its mac, PEERS replaces
  the peer table, ARM_STOP stores the stop frame;
- radio frames, at most :data:`FRAMES_PER_POLL` per poll, each become a
  RADIO_RX to the host. Only the host's table makes peers (the host verified
  the modules' hellos; the master holds no key), so the table stays within
  ESP-NOW's 20 peers whatever a stranger sends;
- the armed stop frame is broadcast STOP_REPEATS times when the stop button is
  pressed (again every :data:`STOP_RESEND_MS` while it is held) and when no
  good serial frame came for :data:`HOST_SILENCE_MS` (again every
  :data:`STOP_RESEND_MS` while the host stays silent);
- at boot and every :data:`STATS_PERIOD_MS`, a LINK_STATS message to the host,
  with the size of the peer table and whether a stop is armed (a master that
  reset has neither: the host sends them again).

An exception escaping a poll is counted (``faults``) and the loop goes on: the
modules' watchdogs do not depend on the master, and its failsafe stop must keep
running.
"""

from vttmod import protocol as p
from vttmod import serial_link as s

HOST_SILENCE_MS = 250  # the host sends every control tick (20 ms): 12 missed ticks
STOP_RESEND_MS = 1000  # repeat the stop while the button is held or the host is silent
STATS_PERIOD_MS = 1000
FRAMES_PER_POLL = 32  # radio frames relayed per poll at most (ESP-NOW queues the rest)


class MasterFirmware:
    """The relay over a board (:class:`vttfw.hw.MasterBoard` or stand-in).

    ``board`` has ``now_ms()``, ``serial`` (``read() -> bytes``, ``write``),
    ``radio`` (``send``, ``recv``, ``add_peer``, ``peers``) and ``stop_pressed()``.
    """

    def __init__(self, board):
        self.board = board
        self.decoder = s.SerialDecoder()
        self.stop_frame = None
        self.peer_table = []  # the host's (SER_PEERS)
        self.counters = {name: 0 for name in s.LINK_STATS_FIELDS}
        now = board.now_ms()
        self.start_ms = now
        self.last_host_ms = now
        self.next_stats = now  # at once: tells the host this master needs its setup
        self.faults = 0
        self.last_fault = None
        self.next_silence_stop = now + HOST_SILENCE_MS
        self.next_button_stop = now
        self.stops_sent = 0

    def run(self, sleep_ms=None):
        if sleep_ms is None:
            import time

            sleep_ms = time.sleep_ms
        while True:
            if not self.poll():
                sleep_ms(1)

    def poll(self):
        """Do what is due now; True if anything arrived. Never raises (counts ``faults``)."""
        try:
            return self._poll()
        except Exception as exc:  # noqa: BLE001 - the relay and the failsafe must go on
            self.faults += 1
            self.last_fault = exc
            return True

    def _poll(self):
        board = self.board
        now = board.now_ms()
        busy = False
        data = board.serial.read()
        if data:
            busy = True
            before = self.decoder.good
            for payload in self.decoder.feed(data):
                self._from_host(payload)
            if self.decoder.good != before:
                self.last_host_ms = now
                self.next_silence_stop = now + HOST_SILENCE_MS
        for _ in range(FRAMES_PER_POLL):
            received = board.radio.recv()
            if received is None:
                break
            busy = True
            self._from_radio(received[0], received[1])
        if board.stop_pressed() and now >= self.next_button_stop:
            self.broadcast_stop()
            self.next_button_stop = now + STOP_RESEND_MS
        if now >= self.next_silence_stop:
            self.broadcast_stop()
            self.next_silence_stop = now + STOP_RESEND_MS
        if now >= self.next_stats:
            self.next_stats = now + STATS_PERIOD_MS
            self._write(s.encode_link_stats(self.link_stats(now)))
        return busy

    def link_stats(self, now):
        counters = self.counters
        counters["serial_good"] = self.decoder.good
        counters["serial_bad_crc"] = self.decoder.bad_crc
        counters["serial_oversize"] = self.decoder.oversize
        counters["uptime_ms"] = now - self.start_ms
        counters["peers"] = len(self.peer_table)
        counters["stop_armed"] = 0 if self.stop_frame is None else 1
        return [counters[name] for name in s.LINK_STATS_FIELDS]

    def broadcast_stop(self):
        """Send the armed stop frame STOP_REPEATS times; False if none is armed."""
        if self.stop_frame is None:
            return False
        for _ in range(p.STOP_REPEATS):
            self._radio_send(s.BROADCAST_MAC, self.stop_frame)
        self.stops_sent += 1
        return True

    def _from_host(self, payload):
        message = s.decode_serial_message(payload)
        if message is None:
            return
        kind, fields = message
        if kind == s.SER_RADIO_TX:
            mac, repeat, frame = fields
            for _ in range(repeat):
                self._radio_send(mac, frame)
        elif kind == s.SER_PEERS:
            self.peer_table = fields
            self.board.radio.set_peers(fields)
        elif kind == s.SER_ARM_STOP:
            self.stop_frame = fields[0]

    def _radio_send(self, mac, frame):
        if self.board.radio.send(mac, frame):
            self.counters["radio_tx_ok"] += 1
        else:
            self.counters["radio_tx_failed"] += 1

    def _from_radio(self, mac, frame):
        header = p.parse_header(frame)
        if header is None or len(mac) != p.MAC_SIZE:
            self.counters["radio_rx_dropped"] += 1
            return
        self.counters["radio_rx"] += 1
        self._write(s.encode_radio_rx(mac, self.board.radio.rssi(mac), frame))

    def _write(self, payload):
        self.board.serial.write(s.encode_serial_frame(payload))
