"""The core layer: the seam between controllers, experiments and every backend.

:mod:`vtt.core.signals` (the typed records: observations, commands, module
settings, controller diagnostics), :mod:`vtt.core.backend` (the interface the
simulator, the emulator and the hardware bridge implement),
:mod:`vtt.core.recorder` (declared columns, recordings), :mod:`vtt.core.runner`
(the control loop), :mod:`vtt.core.mock` (a backend without physics), and the logs:
:mod:`vtt.core.ros2msg`, :mod:`vtt.core.cdr` and :mod:`vtt.core.typehash` (the ROS 2
message layer), :mod:`vtt.core.mcapio` and :mod:`vtt.core.runlog` (MCAP run logs),
:mod:`vtt.core.supervisor` (faults from what the modules report, and the reaction).
Imports neither MuJoCo, serial nor a DDS library.
"""
