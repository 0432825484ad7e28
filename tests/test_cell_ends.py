"""Load cells at the members' ends: the twin's record of its assembly, and a controller that
reads the cells where they sit (vtt-plus), checked against the same controller fed the
members' middle forces."""

import numpy as np
import pytest

from vtt.control.config import ControllerConfig
from vtt.control.reference import Reference
from vtt.control.registry import make_controller
from vtt.core.runner import run
from vtt.core.signals import ModuleState, Observation
from vtt.errors import ControlError
from vtt.sim.backend import PlantParams, SimBackend, SimParams, TrussPlant
from vtt.sim.scene import Scene
from vtt.sim.sensors import LoadCellParams
from vtt.tasks.io import task_from_dict
from vtt.tasks.references import plan
from vtt.tasks.spec import TaskError
from vtt.tasks.trials import task_controller
from vtt.truss.kinematics import lengths_from_positions
from vtt.truss.library import GRASP_NODES, TARGET_NODES, configuration
from vttmod.modes import MODE_FORCE

G = 9.81


def by_hand_bias(truss, P, cells):
    """m g / 2 times the slope of the member seen from its cell's end, each member [N]: a
    cell at the upper end carries that much less of the member's weight than its middle."""
    bias = np.zeros(truss.num_members)
    for member, node in cells.items():
        i = truss.member_index(member)
        a, b = truss.member_nodes[i]
        at, far = (a, b) if truss.node_names[a] == node else (b, a)
        slope = (P[at, 2] - P[far, 2]) / np.linalg.norm(P[at] - P[far])
        bias[i] = -0.5 * truss.member_masses[i] * G * slope
    return bias


def observation(truss, P, forces):
    """The modules' states at pose ``P`` with member forces ``forces``."""
    return reported(truss, lengths_from_positions(truss, P), forces)


def reported(truss, lengths, forces):
    """The modules' states reporting ``lengths`` [m] and ``forces`` [N]."""
    return Observation(0.0, {
        m: ModuleState(float(length), float(f))
        for m, length, f in zip(truss.member_names, lengths, forces, strict=True)
    })  # fmt: skip


def every_cell_at(truss, end):
    return {m: truss.node_names[truss.member_nodes[i][end]]
            for i, m in enumerate(truss.member_names)}  # fmt: skip


@pytest.mark.parametrize("controller", ["paper", "vtt-plus"])  # compiled tick, Python hooks
@pytest.mark.parametrize("name", ["tetrahedron", "double_tetrahedron"])
def test_cells_read_at_their_ends_give_the_commands_of_cells_read_in_the_middle(controller, name):
    truss = configuration(name)
    nodes = GRASP_NODES.get(name) or (TARGET_NODES[name],)
    rng = np.random.default_rng(4)
    P = truss.positions + 0.02 * rng.standard_normal(truss.positions.shape) * ~truss.fixed
    middle = rng.uniform(-20.0, 40.0, truss.num_members)
    cells = {m: truss.node_names[truss.member_nodes[i][rng.integers(2)]]
             for i, m in enumerate(truss.member_names)}  # fmt: skip
    bias = by_hand_bias(truss, P, cells)
    assert np.abs(bias).max() > 3.0  # sloping legs of 1.5 kg members: newtons
    reference = Reference({n: truss.positions[truss.node_index(n)] for n in nodes})
    plain = make_controller(controller, truss, ControllerConfig(nodes))
    knowing = make_controller(controller, truss, ControllerConfig(nodes, load_cell_nodes=cells))
    a = plain.step(observation(truss, P, middle), reference, 0.02)
    b = knowing.step(observation(truss, P, middle + bias), reference, 0.02)
    np.testing.assert_allclose(
        b.diagnostics.F_meas, a.diagnostics.F_meas, atol=1e-9
    )  # the same node forces (eq. 4) from the middle forces
    for i, m in enumerate(truss.member_names):
        if a.members[m].mode == MODE_FORCE:  # each set point as its cell will read it
            assert b.members[m].force == pytest.approx(a.members[m].force + bias[i], abs=1e-9)
        else:
            assert b.members[m] == a.members[m]


def test_vtt_plus_takes_the_backends_record_the_paper_does_not_and_a_given_one_wins():
    truss = configuration("tetrahedron")
    record, own = every_cell_at(truss, 0), every_cell_at(truss, 1)
    nodes = (TARGET_NODES["tetrahedron"],)
    plus = make_controller("vtt-plus", truss, ControllerConfig(nodes), record)
    paper = make_controller("paper", truss, ControllerConfig(nodes), record)
    given = make_controller("vtt-plus", truss, ControllerConfig(nodes, load_cell_nodes=own), record)
    assert dict(plus.config.load_cell_nodes) == record
    assert dict(paper.config.load_cell_nodes) == {}
    assert dict(given.config.load_cell_nodes) == own


@pytest.mark.parametrize("cells, message", [
    ({"m99": "n0"}, "'m99', not a member"),
    ({"m03": "n1"}, "m03's cell at 'n1', not one of its nodes"),
])  # fmt: skip
def test_a_cell_record_naming_the_wrong_member_or_node_is_refused(cells, message):
    truss = configuration("tetrahedron")
    config = ControllerConfig((TARGET_NODES["tetrahedron"],), load_cell_nodes=cells)
    with pytest.raises(ControlError, match=message):
        make_controller("vtt-plus", truss, config)


def test_the_twins_record_names_the_node_whose_body_carries_each_cell():
    truss = configuration("double_tetrahedron")
    at_ends = PlantParams(load_cell=LoadCellParams(at_member_end=True))
    ends_seen = set()
    for seed in range(3):
        plant = TrussPlant(Scene(truss), at_ends, seed)
        for i, member in enumerate(truss.member_names):
            node = truss.node_index(plant.cell_nodes[member])
            assert plant.arrays.cell_body[i] == plant.index.node_bodies[node]
            ends_seen.add(int(node == truss.member_nodes[i][0]))
    assert ends_seen == {0, 1}
    middle = SimParams(plant=PlantParams(load_cell=LoadCellParams(at_member_end=False)))
    with SimBackend(Scene(truss), middle, seed=0) as backend:
        assert dict(backend.load_cell_nodes()) == {}


def test_a_tetrahedron_holding_its_apex_stays_put_when_its_cells_are_read_where_they_sit():
    """The twin's cells at the members' ends: the paper's controller, reading them as the
    middles, drifts centimetres; vtt-plus, given the twin's record, stays within a few mm."""
    truss = configuration("tetrahedron")
    node = TARGET_NODES["tetrahedron"]
    k = truss.node_index(node)
    start = truss.positions[k]
    drift = {}
    for name in ("paper", "vtt-plus"):
        with SimBackend(Scene(truss), seed=2) as backend:
            controller = make_controller(
                name, truss, ControllerConfig((node,)), backend.load_cell_nodes()
            )
            recording = run(controller, backend, lambda t: Reference({node: start}), 6.0, 0.02)
        drift[name] = np.linalg.norm(recording["true_node_positions"][:, k] - start, axis=1).max()
    assert drift["paper"] > 0.01 and drift["vtt-plus"] < 0.004, drift


def test_a_tasks_own_cell_record_is_the_controllers_and_a_bad_one_names_the_task():
    truss = configuration("tetrahedron")
    data = {
        "format": "vtt-task/2", "name": "held", "truss": "tetrahedron",
        "controller": {"name": "vtt-plus", "settings": {"load_cell_nodes": {"m03": "n3"}}},
        "reference": {"type": "node_motion", "node": "n3",
                      "motion": {"type": "hold", "duration": 1.0}},
    }  # fmt: skip
    task = task_from_dict(data)
    controller = task_controller(task, truss, plan(task, truss), {"m03": "n0"})
    assert dict(controller.config.load_cell_nodes) == {"m03": "n3"}  # the robot's record wins
    data["controller"]["settings"]["load_cell_nodes"] = {"m03": "n9"}
    with pytest.raises(TaskError, match="task 'held': controller settings: .*'n9'"):
        task = task_from_dict(data)
        task_controller(task, truss, plan(task, truss))


def test_vtt_plus_places_the_nodes_where_the_loaded_members_put_them():
    """The counters count the band fed: a member under F is (F - F0) / k shorter than its
    count says (F0 at the first tick, where the counts were zeroed). vtt-plus's forward
    kinematics finds the true pose; the paper's is off by millimetres."""
    truss = configuration("tetrahedron")
    node = TARGET_NODES["tetrahedron"]
    k = truss.node_index(node)
    rng = np.random.default_rng(7)
    first = rng.uniform(0.0, 10.0, truss.num_members)
    loaded = first + rng.uniform(20.0, 60.0, truss.num_members)
    P = truss.positions.copy()
    P[k] += [0.01, -0.02, 0.015]
    stiffness = np.array([m.stiffness for m in truss.members])
    counted = lengths_from_positions(truss, P) + (loaded - first) / stiffness

    reference = Reference({node: truss.positions[k]})
    found = {}
    for name in ("paper", "vtt-plus"):
        controller = make_controller(name, truss, ControllerConfig((node,)))
        start = lengths_from_positions(truss, truss.positions)
        controller.step(reported(truss, start, first), reference, 0.02)
        command = controller.step(reported(truss, counted, loaded), reference, 0.02)
        found[name] = command.diagnostics.node_positions[k]
    assert np.linalg.norm(found["vtt-plus"] - P[k]) < 1e-6
    assert np.linalg.norm(found["paper"] - P[k]) > 1e-3
