"""Controllers selectable by name."""

from __future__ import annotations

from collections.abc import Mapping

from vtt.control.baselines import DecoupledController, LengthController, VttPlusController
from vtt.control.config import ControllerConfig
from vtt.control.hybrid import PaperController, TrussController
from vtt.errors import ControlError
from vtt.truss.model import Truss

CONTROLLERS: dict[str, type[TrussController]] = {
    "paper": PaperController,
    "decoupled": DecoupledController,
    "length": LengthController,
    "vtt-plus": VttPlusController,
}


def make_controller(
    name: str, truss: Truss, config: ControllerConfig,
    load_cell_nodes: Mapping[str, str] | None = None, **options: object,
) -> TrussController:  # fmt: skip
    """The controller called ``name`` (paper, decoupled, length, vtt-plus) for ``truss``.

    ``load_cell_nodes``: where the robot's load cells sit (a backend's record, see
    :meth:`vtt.core.backend.Backend.load_cell_nodes`); a controller that reads its cells
    that way (``reads_cell_ends``: vtt-plus) takes it unless ``config`` gives its own."""
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ControlError(
            f"unknown controller '{name}'; available: {sorted(CONTROLLERS)}"
        ) from None
    if options and cls is not LengthController:
        raise ControlError(f"controller '{name}' takes no options, got {sorted(options)}")
    unknown = set(options) - {"grasp_nodes"}
    if unknown:
        raise ControlError(
            f"unknown options {sorted(unknown)} for '{name}'; valid: ['grasp_nodes']"
        )
    if cls.reads_cell_ends and load_cell_nodes and not config.load_cell_nodes:
        config = config.replace(load_cell_nodes=load_cell_nodes)
    return cls(truss, config, **options)  # type: ignore[arg-type]  # grasp_nodes only
