"""Physical parameters of the truss hardware that the paper does not give.

Each value lives here once, with its reasoning. The configuration library
(``vtt.truss.library``) and the default :class:`~vtt.truss.model.Member` use
them; the simulator's actuator and sensor parameters live in ``vtt.sim``, the
hardware facts the module logic shares in :mod:`vttmod.hardware`.
"""

from vttmod.hardware import MEMBER_LENGTH_MAX, MEMBER_LENGTH_MIN

#: Axial stiffness of a member: band column plus load-cell assembly [N/m].
#: The paper gives none. A 1.27 mm nylon band wound into a column of a few cm
#: diameter, in series with a beam load cell, deflects on the order of a
#: centimetre at the 200 N the paper's single-member tests reach: 2e4 N/m.
MEMBER_AXIAL_STIFFNESS = 2.0e4

#: Mass of one member module [kg]: motor, ESP32, battery, load cell, band spool.
#: Not given; docs/design.md's example uses 1.5 kg, in line with a 118 RPM planetary
#: gear motor (~0.3 kg), a 2S battery, the band and the printed housing.
MEMBER_MASS = 1.5

#: Mass of one node (passive spherical joint and its sphere) [kg]; docs/design.md's example.
NODE_MASS = 0.4

#: Member stroke [min, max] [m] (vttmod.hardware, with the module logic's defaults).
MEMBER_LENGTH_LIMITS = (MEMBER_LENGTH_MIN, MEMBER_LENGTH_MAX)

#: Allowed axial force [min, max] [N], positive in compression. The paper ramps
#: a single member to 200 N in compression; the zipped band holds less in
#: tension. docs/design.md's example values.
MEMBER_FORCE_LIMITS = (-150.0, 250.0)

#: Standard gravity [m/s^2], world z up.
GRAVITY = 9.81
