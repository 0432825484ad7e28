"""Run logs (MCAP, ROS 2 ``cdr``) read back by readers that are not the project's.

A short grasp trial in the twin gives a real recording; its log is decoded with
``mcap`` + ``mcap-ros2-support`` (CRCs checked) and with ``rosbags``, and compared
with the recording. A writer killed with SIGKILL leaves a file that the ``mcap``
streaming reader reads up to the kill, and that recovery turns into a finished one.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from vtt.backends.runner import Recording
from vtt.cli import main
from vtt.core.mcapio import McapWriter, read_records, recover
from vtt.core.runlog import LogLayout, RunLog, force_colour, read_log, write_columns
from vtt.errors import LogFileError
from vtt.experiments import manipulation
from vtt.experiments.common import SimParams, TrialSpec
from vtt.truss.library import double_tetrahedron
from vttmod.modes import STATUS_SENSOR

GRASP_NODES = tuple(manipulation.GRASP_NODES[manipulation.CONFIGURATION])


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    spec = TrialSpec(
        "manipulation", "xy_circle/paper/seed1", "paper", 1,
        {"trajectory": "xy_circle", "motion_time": 0.5},
    )  # fmt: skip
    out = tmp_path_factory.mktemp("trial")
    result = manipulation.run_trial(spec, SimParams(), out)
    assert result.recording is not None
    return Recording.load(out / result.recording)


@pytest.fixture(scope="module")
def layout() -> LogLayout:
    return LogLayout.of_truss(double_tetrahedron(), GRASP_NODES)


@pytest.fixture(scope="module")
def log_path(
    recording: Recording, layout: LogLayout, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    return write_columns(path, layout, recording.signals, recording.metadata)


def _decoded(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message by topic, decoded by mcap-ros2-support with the CRCs checked."""
    topics: dict[str, list[tuple[int, object]]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, []).append((message.log_time, decoded))
    return topics


def test_every_column_round_trips_equal_to_the_recording(
    recording: Recording, log_path: Path, layout: LogLayout
) -> None:
    log = read_log(log_path)
    assert log.complete
    assert log.layout == layout
    assert list(log.signals) == list(recording.signals)
    for name, value in recording.signals.items():
        back = log.signals[name]
        assert back.dtype == value.dtype and back.shape == value.shape, name
        assert np.array_equal(back, value, equal_nan=value.dtype.kind == "f"), name
    assert log.metadata == recording.metadata


def test_member_states_decoded_by_mcap_ros2_equal_the_recording(
    recording: Recording, log_path: Path
) -> None:
    states = _decoded(log_path)["/vtt/member_states"]
    assert len(states) == len(recording["time"])
    for k, (log_time, message) in enumerate(states):
        assert list(message.name) == list(recording.members)
        assert np.array_equal(message.position, recording["length"][k])
        assert np.array_equal(message.effort, recording["force"][k])
        assert log_time == round(recording["time"][k] * 1e9)
        stamp = message.header.stamp
        assert stamp.sec * 10**9 + stamp.nanosec == log_time
    t, length = recording["time"], recording["length"]
    rate = (length[1:] - length[:-1]) / (t[1:] - t[:-1])[:, None]
    velocities = np.array([m.velocity for _, m in states])
    np.testing.assert_allclose(velocities[1:], rate, rtol=1e-12, atol=1e-12)


def test_tf_and_node_topics_carry_the_controller_columns(
    recording: Recording, log_path: Path, layout: LogLayout
) -> None:
    topics = _decoded(log_path)
    tf = topics["/tf"]
    for k, (_, message) in enumerate(tf):
        frames = {t.child_frame_id: t for t in message.transforms}
        assert list(frames) == list(layout.nodes)
        for i, node in enumerate(layout.nodes):
            v = frames[node].transform.translation
            assert [v.x, v.y, v.z] == list(recording["node_positions"][k, i])
            assert frames[node].header.frame_id == "world"
    for j, node in enumerate(GRASP_NODES):
        wrench = topics[f"/vtt/nodes/{node}/wrench"]
        measured = np.array(
            [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in wrench]
        )
        assert np.array_equal(measured, recording["F_meas"][:, j])
        target = topics[f"/vtt/nodes/{node}/reference_position"]
        points = np.array([[m.point.x, m.point.y, m.point.z] for _, m in target])
        assert np.array_equal(points, recording["P_des"][:, j])


def test_rosbags_reads_every_message_of_the_log(recording: Recording, log_path: Path) -> None:
    counts: dict[str, int] = {}
    with AnyReader([log_path]) as reader:
        for connection, _t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/vtt/member_states":
                k = counts[connection.topic] - 1
                assert np.array_equal(message.position, recording["length"][k])
    summary = read_records(log_path)
    assert sum(counts.values()) == len(summary.messages)
    assert counts["/vtt/member_states"] == len(recording["time"])
    assert all(f"/vtt/signals/{name}" in counts for name in recording.signals)


def test_markers_colour_members_by_force(
    recording: Recording, log_path: Path, layout: LogLayout
) -> None:
    markers = _decoded(log_path)["/vtt/markers"]
    times = recording["time"]
    assert 0.08 <= times[-1] / len(markers) <= 0.12  # ten a second
    log_time, message = markers[-1]
    k = int(np.searchsorted(times, log_time * 1e-9 - 1e-9))
    members = next(m for m in message.markers if m.ns == "members")
    assert len(members.points) == 2 * len(layout.members)
    for i, force in enumerate(recording["force"][k]):
        colour = members.colors[2 * i]
        expected = force_colour(float(force), layout.force_scale)
        np.testing.assert_allclose([colour.r, colour.g, colour.b, colour.a], expected, atol=1e-6)
    labels = sorted(m.text for m in message.markers if m.ns == "labels")
    assert labels == sorted(layout.nodes)


def test_force_colour_is_red_in_compression_blue_in_tension_and_saturates() -> None:
    assert force_colour(0.0, 100.0) == (0.75, 0.75, 0.75, 1.0)
    assert force_colour(100.0, 100.0) == (1.0, 0.0, 0.0, 1.0)
    assert force_colour(-250.0, 100.0) == (0.0, 0.0, 1.0, 1.0)
    r, g, b, _ = force_colour(30.0, 100.0)
    assert r > g == b
    assert force_colour(float("nan"), 100.0) == (0.0, 0.0, 0.0, 1.0)


def test_a_module_fault_reaches_diagnostics_at_once(tmp_path: Path) -> None:
    layout = LogLayout(members=("m0", "m1"))
    path = tmp_path / "fault.mcap"
    with RunLog(path, layout) as log:
        for k in range(10):
            status = [0, STATUS_SENSOR if k >= 7 else 0]
            log.tick({"time": 0.01 * k, "mode": [1, 1], "status": status})
    diagnostics = _decoded(path)["/diagnostics"]
    assert [t for t, _ in diagnostics] == [0, 70_000_000]  # the first tick, then the change
    faulty = diagnostics[-1][1].status[1]
    assert (faulty.level, faulty.hardware_id, faulty.message) == (2, "m1", "sensor")
    assert diagnostics[-1][1].status[0].level == 0


def test_chunks_hold_at_most_a_second_of_data(log_path: Path) -> None:
    with log_path.open("rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) >= 7  # 7.5 s of data
    assert all(c.message_end_time - c.message_start_time < 10**9 for c in chunks)


def test_a_column_that_changes_shape_is_refused(tmp_path: Path) -> None:
    with RunLog(tmp_path / "bad.mcap", LogLayout(members=("m0",))) as log:
        log.tick({"time": 0.0, "x": [1.0, 2.0]})
        with pytest.raises(LogFileError, match="'x' changed shape"):
            log.tick({"time": 0.1, "x": [1.0]})


def test_a_file_cut_anywhere_reads_its_complete_chunks(tmp_path: Path) -> None:
    path = tmp_path / "small.mcap"
    with path.open("wb") as stream:
        writer = McapWriter(stream, chunk_seconds=0.05)
        schema = writer.add_schema("t", "ros2msg", b"float64 data\n")
        channel = writer.add_channel("/x", schema)
        for k in range(40):
            writer.write(channel, k * 10_000_000, bytes([0, 1, 0, 0]) + np.float64(k).tobytes())
        writer.finish()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    previous = 0
    for end in range(8, len(data), 7):
        cut.write_bytes(data[:end])
        messages = read_records(cut).messages
        assert len(messages) >= previous
        assert [m.sequence for m in messages] == list(range(len(messages)))
        previous = len(messages)
    assert read_records(path).complete and len(read_records(path).messages) == 40


def test_not_an_mcap_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"hello")
    with pytest.raises(LogFileError, match="not an MCAP file"):
        read_records(path)


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from vtt.core.runlog import LogLayout, RunLog

    layout = LogLayout(members=("m0", "m1", "m2"))
    log = RunLog(sys.argv[1], layout)
    for k in range(100_000):  # 100 ticks a second, in real time, until killed
        t = 0.01 * k
        log.tick({"time": t, "length": [1.0 + t, 1.1, 1.2], "force": [t, 0.0, -t]})
        if k % 50 == 0:
            print(f"{t:.2f}", flush=True)
        time.sleep(0.01)
    """
)


def test_a_log_killed_with_sigkill_reads_up_to_the_kill_and_recovers(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1] / "src")),
    )
    try:
        assert child.stdout is not None
        written = 0.0
        while written < 2.5:  # bounded: the writer prints every half second
            line = child.stdout.readline()
            assert line, "the writer ended before it was killed"
            written = float(line)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL

    times = []  # a streaming reader, records in file order, until the cut
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if type(record).__name__ == "Message" and record.channel_id == 1:
                    times.append(record.log_time * 1e-9)
        except (McapError, struct.error):
            pass  # the file ends inside the chunk the kill interrupted
    assert times and times[-1] >= written - 1.0 - 0.05
    assert times == sorted(times)

    assert main(["log", "recover", str(path)]) == 0
    recovered = _decoded(path)
    assert len(recovered["/vtt/member_states"]) >= len(times)
    log = read_log(path)
    assert log.complete and log.signals["time"][-1] >= written - 1.05


def test_export_npz_equals_the_recording(
    recording: Recording, log_path: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run.npz"
    assert main(["export", str(log_path), "--npz", "-o", str(out)]) == 0
    exported = Recording.load(out)
    assert exported.members == recording.members
    assert exported.metadata == recording.metadata
    for name, value in recording.signals.items():
        assert np.array_equal(exported[name], value, equal_nan=value.dtype.kind == "f"), name


def test_recover_of_a_finished_log_keeps_every_message(log_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "copy.mcap"
    recover(log_path, out)
    assert len(read_records(out).messages) == len(read_records(log_path).messages)
    assert {k: len(v) for k, v in _decoded(out).items()} == {
        k: len(v) for k, v in _decoded(log_path).items()
    }
