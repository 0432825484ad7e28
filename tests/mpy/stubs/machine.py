"""Stand-in for MicroPython's ``machine`` in tests: one board of :mod:`vttfw.fake_hw`.

``Pin(n)`` returns the one pin object of GPIO n, so a test and the code under test
see the same pin. No ``Encoder``: the firmware's pin-interrupt quadrature path is
the one exercised (tests add an encoder by setting ``machine.Encoder``).
:func:`HX711Chip` answers the bit-banged read.
"""

from vttfw.fake_hw import FakeMachine
from vttfw.fake_hw import HX711Chip as _HX711Chip

_board = FakeMachine()
Pin = _board.Pin
PWM = _board.PWM


def reset_pins():
    _board.reset()


def HX711Chip(dout, sck, raw=0):  # noqa: N802 - stands in for a class of the chip
    """An HX711 on this board's GPIOs ``dout`` and ``sck`` reading ``raw``."""
    return _HX711Chip(_board, dout, sck, raw)
