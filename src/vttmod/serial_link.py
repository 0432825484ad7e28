"""Serial link between the host and the master ESP32: COBS frames with a CRC.

On the wire each message is ``0x00 || COBS(payload || crc16_le(payload)) || 0x00``.
COBS removes every zero byte from the frame, so 0x00 only ever marks a frame's
boundary: after garbage, a lost byte or a reset of either side, the receiver is
back in step at the next zero. The leading zero (empty frames are skipped)
ends any garbage before the frame, so the first frame after it gets through.
The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF); it catches every
burst error up to 16 bits, plenty for a short USB serial hop. Authentication
is not needed here: the radio frames inside carry their own tags.

Payloads (first byte = kind):

    SER_RADIO_TX   host -> master   mac(6) repeat(1) radio frame  (mac FF..FF = broadcast)
    SER_RADIO_RX   master -> host   mac(6) rssi(int8 dBm) radio frame
    SER_PEERS      host -> master   mac(6) * n: the peer table, slot = index, n <= 20
    SER_ARM_STOP   host -> master   a signed stop frame the master broadcasts
                                    STOP_REPEATS times on its own when the host link
                                    goes silent or its stop button is pressed
    SER_LINK_STATS master -> host   uint32 counters, see LINK_STATS_FIELDS; the
                                    last two say whether the master still has its
                                    setup (peers, armed stop): after a reset of the
                                    master it has neither, and the host sends both again
"""

import struct

from vttmod.protocol import MAC_SIZE, MAX_FRAME, MAX_SLOTS

SER_RADIO_TX = 0x01
SER_RADIO_RX = 0x02
SER_PEERS = 0x03
SER_ARM_STOP = 0x04
SER_LINK_STATS = 0x05

BROADCAST_MAC = b"\xff" * MAC_SIZE
MAX_SERIAL_PAYLOAD = 1 + MAC_SIZE + 1 + MAX_FRAME  # largest payload: a radio tx or rx
LINK_STATS_FIELDS = (
    "radio_tx_ok",
    "radio_tx_failed",
    "radio_rx",
    "radio_rx_dropped",
    "serial_good",
    "serial_bad_crc",
    "serial_oversize",
    "uptime_ms",
    "peers",  # size of the peer table the host installed
    "stop_armed",  # 1 once the host armed the failsafe stop (0 after a reset of the master)
)
_LINK_STATS = "<" + "I" * len(LINK_STATS_FIELDS)


def _crc16_table():
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC16_TABLE = _crc16_table()  # one lookup per byte: the bit loop is slow in MicroPython


def crc16_ccitt(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789" is 0x29B1)."""
    table = _CRC16_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ byte]
    return crc


def cobs_encode(data):
    """Consistent Overhead Byte Stuffing of ``data``: the result has no zero byte."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out.extend(block)
            block = bytearray()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out.extend(block)
                block = bytearray()
    out.append(len(block) + 1)
    out.extend(block)
    return bytes(out)


def cobs_decode(data):
    """Inverse of :func:`cobs_encode`, or None if ``data`` is not valid COBS."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        block = data[i + 1 : i + code]
        if 0 in block:
            return None
        out.extend(block)
        i += code
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


def encode_serial_frame(payload):
    """Bytes to write to the serial port for one payload (delimiter included)."""
    if len(payload) > MAX_SERIAL_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_SERIAL_PAYLOAD}")
    encoded = cobs_encode(bytes(payload) + struct.pack("<H", crc16_ccitt(payload)))
    return b"\x00" + encoded + b"\x00"


class SerialDecoder:
    """Streaming decoder: ``feed(bytes) -> list of payloads``; never raises, bounded memory.

    Counters: ``good`` frames, ``bad_crc`` (bad COBS, too short or wrong CRC),
    ``oversize`` (longer than the largest valid frame; dropped up to the next
    delimiter), ``garbage`` bytes that were not part of a good frame.
    """

    def __init__(self, max_payload=MAX_SERIAL_PAYLOAD):
        # COBS adds one byte per 254 plus one; the CRC adds two.
        self.max_encoded = max_payload + 2 + (max_payload + 2) // 254 + 1
        self._buffer = bytearray()
        self._discarding = False  # inside an oversize frame, until the next delimiter
        self.good = 0
        self.bad_crc = 0
        self.oversize = 0
        self.garbage = 0

    def feed(self, data):
        frames = []
        data = bytes(data)
        start = 0
        n = len(data)
        while start < n:
            end = data.find(b"\x00", start)
            chunk = data[start:] if end < 0 else data[start:end]
            if self._discarding:
                self.garbage += len(chunk)
            elif len(self._buffer) + len(chunk) > self.max_encoded:
                self.garbage += len(self._buffer) + len(chunk)
                self.oversize += 1
                self._buffer = bytearray()
                self._discarding = True
            else:
                self._buffer.extend(chunk)
            if end < 0:
                break
            if self._discarding:
                self._discarding = False
            elif self._buffer:
                payload = self._finish(bytes(self._buffer))
                if payload is not None:
                    frames.append(payload)
                self._buffer = bytearray()
            start = end + 1
        return frames

    def _finish(self, encoded):
        decoded = cobs_decode(encoded)
        if decoded is not None and len(decoded) > 2:
            payload = decoded[:-2]
            if struct.unpack("<H", decoded[-2:])[0] == crc16_ccitt(payload):
                self.good += 1
                return payload
        self.bad_crc += 1
        self.garbage += len(encoded)
        return None


# Master <-> host payloads.


def _check_mac(mac):
    mac = bytes(mac)
    if len(mac) != MAC_SIZE:
        raise ValueError(f"mac of {len(mac)} bytes; needs {MAC_SIZE}")
    return mac


def _check_frame(frame):
    frame = bytes(frame)
    if not 0 < len(frame) <= MAX_FRAME:
        raise ValueError(f"radio frame of {len(frame)} bytes; needs 1..{MAX_FRAME}")
    return frame


def encode_radio_tx(mac, frame, repeat=1):
    """Ask the master to send ``frame`` to ``mac`` (BROADCAST_MAC for all), ``repeat`` times."""
    if not 1 <= repeat <= 255:
        raise ValueError(f"repeat {repeat!r} is not in 1..255")
    return bytes([SER_RADIO_TX]) + _check_mac(mac) + bytes([repeat]) + _check_frame(frame)


def encode_radio_rx(mac, rssi, frame):
    """The master heard ``frame`` from ``mac`` at ``rssi`` [dBm]."""
    rssi = max(-128, min(127, int(rssi)))
    return bytes([SER_RADIO_RX]) + _check_mac(mac) + struct.pack("<b", rssi) + _check_frame(frame)


def encode_peers(macs):
    """The master's peer table; module slot = index in ``macs``."""
    if len(macs) > MAX_SLOTS:
        raise ValueError(f"{len(macs)} peers; ESP-NOW allows at most {MAX_SLOTS}")
    return bytes([SER_PEERS]) + b"".join([_check_mac(mac) for mac in macs])


def encode_arm_stop(stop_frame):
    """Give the master a signed stop frame to send on its own (see module docstring)."""
    return bytes([SER_ARM_STOP]) + _check_frame(stop_frame)


def encode_link_stats(counters):
    """``counters``: the values of LINK_STATS_FIELDS, in order (wrapped to uint32)."""
    if len(counters) != len(LINK_STATS_FIELDS):
        raise ValueError(f"{len(counters)} counters; needs {LINK_STATS_FIELDS!r}")
    return bytes([SER_LINK_STATS]) + struct.pack(
        _LINK_STATS, *[int(c) & 0xFFFFFFFF for c in counters]
    )


def decode_serial_message(payload):
    """(kind, fields) of a master <-> host payload, or None if malformed.

    Fields: RADIO_TX (mac, repeat, frame); RADIO_RX (mac, rssi, frame);
    PEERS (list of macs); ARM_STOP (frame,); LINK_STATS (counters tuple).
    """
    try:
        return _decode_serial_message(bytes(payload))
    except Exception:  # a decoder never raises
        return None


def _decode_serial_message(payload):
    if not payload:
        return None
    kind, body = payload[0], payload[1:]
    if kind in (SER_RADIO_TX, SER_RADIO_RX):
        if not MAC_SIZE + 2 <= len(body) <= MAC_SIZE + 1 + MAX_FRAME:
            return None
        mac, frame = body[:MAC_SIZE], body[MAC_SIZE + 1 :]
        if kind == SER_RADIO_TX:
            repeat = body[MAC_SIZE]
            return None if repeat == 0 else (kind, (mac, repeat, frame))
        return kind, (mac, struct.unpack_from("<b", body, MAC_SIZE)[0], frame)
    if kind == SER_PEERS:
        if len(body) % MAC_SIZE or len(body) > MAX_SLOTS * MAC_SIZE:
            return None
        return kind, [body[i : i + MAC_SIZE] for i in range(0, len(body), MAC_SIZE)]
    if kind == SER_ARM_STOP:
        return (kind, (body,)) if 0 < len(body) <= MAX_FRAME else None
    if kind == SER_LINK_STATS:
        if len(body) != struct.calcsize(_LINK_STATS):
            return None
        return kind, struct.unpack(_LINK_STATS, body)
    return None
