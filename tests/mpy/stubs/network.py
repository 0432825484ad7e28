"""Stand-in for MicroPython's ``network``: a station whose mac a test sets (``mac``), the
``network`` module of a :class:`vttfw.fake_hw.FakeRadio`."""

from vttfw.fake_hw import FakeRadio

STA_IF = 0
mac = b"\x24\x0a\xc4\x00\x00\x01"

WLAN = FakeRadio(lambda: mac, None).network.WLAN
