"""Compile (or load from numba's disk cache) everything the twin runs, once, ahead of a run.

``./quickstart`` runs this after installing, so that the first ``vtt run`` or
``vtt reproduce`` does not pay the compilation (tens of seconds on a small
machine; a second or so once cached). Each compiled function is compiled for the
argument types a run gives it: a short closed loop of the paper controller on a
scene with a radio link and one without, the plant stepped alone as the emulator
does, and the sensor and link models' own entry points.

    python -m vtt.sim.warmup
"""

from __future__ import annotations

import time

import numpy as np

from vtt.control.config import ControllerConfig
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.runner import run
from vtt.sim.actuator import SpiralZipperParams, extension_rate
from vtt.sim.backend import SimBackend, SimParams, TrussPlant
from vtt.sim.link import LinkParams, RadioLinks
from vtt.sim.scene import Scene
from vtt.sim.sensors import LoadCell, LoadCellParams, ToothCounter, ToothCounterParams
from vtt.truss.library import TARGET_NODES, configuration


def warm_up() -> None:
    """Run every compiled path once on a tetrahedron."""
    truss = configuration("tetrahedron")
    node = TARGET_NODES["tetrahedron"]
    hold = {node: truss.positions[truss.node_index(node)]}
    for params in (SimParams(), SimParams(link=None)):
        controller = make_controller("paper", truss, ControllerConfig((node,)))
        run(controller, SimBackend(Scene(truss), params), lambda t: Reference(hold), 0.06, 0.02)
    plant = TrussPlant(Scene(truss))
    plant.actuate(np.zeros(truss.num_members))
    plant.step_period()
    rng = np.random.default_rng(0)
    links = RadioLinks(LinkParams(), 2, rng)
    links.send(0.0, ["a", "b"], 10)
    links.deliver(1.0)
    LoadCell(LoadCellParams(), 2, rng).update(1.0, np.zeros(2))
    ToothCounter(ToothCounterParams(), np.ones(2), rng).count(np.ones(2))
    extension_rate(SpiralZipperParams(), np.zeros(2), np.zeros(2), np.ones(2), (0.5, 2.0))


def main() -> None:
    start = time.perf_counter()
    warm_up()
    print(f"vtt: the twin's compiled code is ready ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
