"""Stand-in for MicroPython's ``espnow`` in tests: one radio of :mod:`vttfw.fake_hw`.

A test reads what was sent from ``sent`` (list of (sender mac, to mac, frame))
and hands frames to the receiver with ``deliver`` (on the ESPNow object).
"""

import network

from vttfw.fake_hw import FakeRadio

sent = []


def _transmit(sender, to, frame):
    sent.append((sender, to, frame))
    return True


_radio = FakeRadio(lambda: network.mac, _transmit)
ESPNow = _radio.espnow.ESPNow


def clear():
    del sent[:]
    del _radio.inbox[:]
