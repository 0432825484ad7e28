"""A live 3D view of a truss in the browser, served by viser on the loopback interface.

:class:`TrussViewer` draws :class:`~vtt.viewer.frames.Frame` s: the members as
lines coloured by force (:func:`vtt.colors.force_colors`: compression red,
tension blue) with a colour scale, the nodes with their names, the targets and
the measured grasp points, the objects. It keeps every frame it is given, so a
recording can be played, paused and scrubbed, and a live run can be scrubbed
back while it goes on. Frames are drawn by the viewer's own thread at most
:data:`DRAW_RATE` times a second: giving it a frame costs the run a list append.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from vtt.colors import FORCE_SCALE, check_force_scale, force_colors
from vtt.errors import DisplayError, require
from vtt.truss.library import NODE_SPHERE_RADIUS
from vtt.viewer.frames import Frame, Layout

#: The only interface the viewer listens on: a view of a robot is not for the network.
HOST = "127.0.0.1"

#: Most frames drawn per second [1/s]; a browser shows no more, and the run is not slowed.
DRAW_RATE = 30.0

#: Playback speeds offered, as multiples of real time.
SPEEDS = ("0.25", "0.5", "1", "2", "4", "10")

#: Where a node's name is written, from the node [m]: above its disc, not over it.
LABEL_OFFSET = np.array([0.0, 0.0, 1.5 * NODE_SPHERE_RADIUS])

#: Width of a member's line on the screen [px], wide enough to read its colour.
MEMBER_WIDTH = 6.0

NODE_RGB = (40, 40, 40)
TARGET_RGB = (20, 170, 60)
GRASP_RGB = (255, 150, 0)
BOX_RGB = (180, 140, 90)

# three.js's ACES filmic tone mapping (exposure 1), which viser's renderer applies to
# every colour it draws, as the two matrices and the rational fit of its shader.
_ACES_IN = np.array(
    [[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]]
)
_ACES_OUT = np.array(
    [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]]
)


def displayed_rgb(rgb: np.ndarray) -> np.ndarray:
    """How the browser shows a line of colour ``rgb`` (..., 3) in [0, 1]: (..., 3) in [0, 1].

    viser hands a vertex colour to three.js as a linear value; the renderer tone-maps
    it (ACES filmic) and encodes the result as sRGB. The colour scale is drawn through
    this, so that it shows the members' colours as the scene does.
    """
    colour = np.asarray(rgb, dtype=float) / 0.6 @ _ACES_IN.T
    fitted = (colour * (colour + 0.0245786) - 0.000090537) / (
        colour * (0.983729 * colour + 0.4329510) + 0.238081
    )
    linear = np.clip(fitted @ _ACES_OUT.T, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


def colour_scale_image(force_scale: float, width: int = 256, height: int = 14) -> np.ndarray:
    """The colour scale, tension (-scale) on the left to compression (+scale), RGB uint8."""
    forces = np.linspace(-force_scale, force_scale, width)
    row = displayed_rgb(force_colors(forces, force_scale)[:, :3])
    return np.repeat((255 * row + 0.5).astype(np.uint8)[None], height, axis=0)


def _uint8(rgb: np.ndarray) -> np.ndarray:
    return (255 * np.asarray(rgb) + 0.5).astype(np.uint8)


def _flat(rgb: tuple[int, int, int], shape: tuple[int, ...]) -> np.ndarray:
    """One colour for every point of line segments of ``shape`` (S, 2, 3)."""
    return np.broadcast_to(np.array(rgb, np.uint8), shape).copy()


def _crosses(points: np.ndarray, half: float) -> np.ndarray:
    """Three axis-aligned segments of half-length ``half`` [m] through each point: (3K, 2, 3)."""
    arms = half * np.eye(3)
    ends = np.stack([points[:, None, :] - arms, points[:, None, :] + arms], axis=2)
    return ends.reshape(-1, 2, 3).astype(np.float32)


class TrussViewer:
    """A browser view of one truss on ``http://127.0.0.1:<port>``; use as a context manager.

    Args:
        layout: The run's fixed layout (truss, target nodes, objects).
        port: TCP port to serve on; None picks a free one.
        force_scale: Member force drawn fully red / blue [N].
        live: The frames come from a running task (offers "follow live").
    """

    def __init__(
        self,
        layout: Layout,
        port: int | None = None,
        force_scale: float = FORCE_SCALE,
        live: bool = False,
    ) -> None:
        viser = require("viser", "view")
        if port is not None and not (isinstance(port, int) and 0 < port < 65536):
            raise DisplayError(f"port must be an integer in 1..65535, got {port!r}")
        self.layout = layout
        self.force_scale = check_force_scale(force_scale)
        try:
            self._server = viser.ViserServer(host=HOST, port=port or 0, verbose=False)
        except OSError as exc:
            raise DisplayError(f"cannot serve the viewer on {HOST}:{port}: {exc}") from exc
        if port is not None and self._server.get_port() != port:
            found = self._server.get_port()
            self._server.stop()  # viser moved to the next free port: not the one asked for
            raise DisplayError(
                f"port {port} is in use; choose another with --port, or leave it out "
                f"for a free one (e.g. {found})"
            )
        # viser's client can ask the server to open a public share tunnel; a view of
        # a robot stays on this machine, so the request does nothing.
        self._server.request_share_url = lambda *args, **kwargs: None
        self._frames: list[Frame] = []
        self._times: list[float] = []
        self._lock = threading.Lock()
        self._index = -1  # frame to show
        self._drawn = -1  # frame on the screen
        self._playing = False
        self._follow = live
        self._play_time = 0.0
        self._stop = threading.Event()
        try:
            self._build_scene()
            self._build_gui(live)
        except BaseException:
            self._server.stop()  # nothing is left serving after a failed start
            raise
        self._thread = threading.Thread(target=self._loop, name="vtt-viewer", daemon=True)
        self._thread.start()

    # --- public ------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return int(self._server.get_port())

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    @property
    def server(self):  # the viser server, for a caller that adds its own elements
        return self._server

    @property
    def frame_count(self) -> int:
        with self._lock:
            return len(self._frames)

    def frame(self, index: int) -> Frame:
        """Frame ``index`` of those given (negative counts from the end)."""
        with self._lock:
            return self._frames[index]

    @property
    def shown(self) -> int:
        """Index of the frame on the screen (-1 before the first is drawn)."""
        with self._lock:
            return self._drawn

    def append(self, frame: Frame) -> None:
        """Add the next frame of a run (times must not decrease); shown when following live."""
        self._check(frame)
        with self._lock:
            if self._times and frame.time < self._times[-1]:
                raise DisplayError(
                    f"frame at t = {frame.time} s comes after one at t = {self._times[-1]} s"
                )
            self._frames.append(frame)
            self._times.append(frame.time)
            if self._follow or self._index < 0:
                self._index = len(self._frames) - 1

    def extend(self, frames: Iterable[Frame]) -> None:
        """Add a recording's frames; the first is shown, paused."""
        for frame in frames:
            self.append(frame)

    def show(self, index: int) -> None:
        """Show frame ``index`` (negative counts from the end) and stop following live."""
        with self._lock:
            count = len(self._frames)
            if not -count <= index < count:
                raise DisplayError(f"frame {index} does not exist; there are {count} frames")
            self._index = index % count
            self._play_time = self._times[self._index]
            self._follow = False

    def play(self, playing: bool = True) -> None:
        """Play from the frame shown at the chosen speed, or pause."""
        with self._lock:
            self._playing = playing and bool(self._frames)
            if self._playing and self._index == len(self._frames) - 1:
                self._index = 0  # at the end: play from the start again
                self._play_time = self._times[0]
            self._follow = self._follow and not self._playing

    def wait_drawn(self, timeout: float = 5.0) -> bool:
        """Wait until the frame chosen last is drawn; False after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if self._drawn == self._index:
                    return True
            time.sleep(0.01)
        return False

    def serve_forever(self) -> None:
        """Block until interrupted (Ctrl-C) while the viewer serves."""
        while not self._stop.wait(0.5):
            pass

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._server.stop()

    def __enter__(self) -> TrussViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- drawing -----------------------------------------------------------------------
    def _check(self, frame: Frame) -> None:
        layout = self.layout
        expected = {
            "node_positions": (len(layout.node_names), 3),
            "member_forces": (len(layout.member_names),),
            "targets": (len(self.layout.target_nodes), 3),
            "box_positions": (len(self.layout.boxes), 3),
        }
        for name, shape in expected.items():
            if getattr(frame, name).shape != shape:
                raise DisplayError(
                    f"frame {name} has shape {getattr(frame, name).shape}, expected {shape} "
                    f"for the layout of '{layout.name}'"
                )

    def _build_scene(self) -> None:
        scene = self._server.scene
        layout = self.layout
        P = layout.positions
        scene.set_up_direction("+z")
        low = P.min(axis=0)
        span = float(np.ptp(P, axis=0).max()) or 1.0
        scene.add_grid(
            "/ground",
            width=2.5 * span,
            height=2.5 * span,
            cell_size=0.1,
            section_size=0.5,
            position=(float(P[:, 0].mean()), float(P[:, 1].mean()), low[2] - NODE_SPHERE_RADIUS),
        )
        self._members = scene.add_line_segments(
            "/truss/members",
            P[layout.member_nodes],
            self._member_colours(np.zeros(len(layout.member_names))),
            thickness=MEMBER_WIDTH,
            thickness_units="screen",
        )
        self._nodes = scene.add_point_cloud(
            "/truss/nodes",
            P,
            NODE_RGB,
            point_size=1.5 * NODE_SPHERE_RADIUS,
            point_shape="circle",
            point_shading="flat",
            precision="float32",
        )
        self._labels = [
            scene.add_label(
                f"/truss/labels/{name}", name, position=P[i] + LABEL_OFFSET, anchor="bottom-left"
            )
            for i, name in enumerate(layout.node_names)
        ]
        k = len(self.layout.target_nodes)
        self._targets = scene.add_point_cloud(
            "/targets/positions",
            np.zeros((max(k, 1), 3)),
            TARGET_RGB,
            point_size=1.75 * NODE_SPHERE_RADIUS,
            point_shape="diamond",
            point_shading="flat",
            precision="float32",
            visible=False,
        )
        # A grasp point is at its node: a cross whose arms reach out of the node's disc.
        self._grasp, self._errors = (
            scene.add_line_segments(
                f"/targets/{name}",
                np.zeros((count * max(k, 1), 2, 3)),
                rgb,
                thickness=width,
                thickness_units="screen",
                visible=False,
            )
            for name, count, rgb, width in (
                ("grasp_points", 3, GRASP_RGB, 3.0),
                ("errors", 1, TARGET_RGB, 2.0),
            )
        )
        self._boxes = []
        for box in self.layout.boxes:
            if box.size is None:
                handle = scene.add_label(f"/objects/{box.name}", f"{box.name} (size unknown)")
            else:
                handle = scene.add_box(
                    f"/objects/{box.name}", BOX_RGB, box.size, opacity=0.85, cast_shadow=False
                )
            self._boxes.append(handle)
        camera = self._server.initial_camera
        centre = 0.5 * (P.min(axis=0) + P.max(axis=0))
        camera.look_at = tuple(centre)
        view = np.array([0.8, -1.0, 0.6])  # from the front right, above: the whole truss in view
        camera.position = tuple(centre + 1.3 * span * view / np.linalg.norm(view))

    def _member_colours(self, forces: np.ndarray) -> np.ndarray:
        rgb = _uint8(force_colors(forces, self.force_scale)[:, :3])
        return np.repeat(rgb[:, None, :], 2, axis=1)

    def _draw(self, frame: Frame, index: int, count: int) -> None:
        P = frame.node_positions
        with self._server.atomic():
            self._members.points = P[self.layout.member_nodes].astype(np.float32)
            self._members.colors = self._member_colours(frame.member_forces)
            self._nodes.points = P.astype(np.float32)
            for label, position in zip(self._labels, P, strict=True):
                label.position = tuple(position + LABEL_OFFSET)
            targets, grasp = frame.targets, frame.grasp_points
            shown = np.isfinite(targets).all(axis=1) & np.isfinite(grasp).all(axis=1)
            if shown.any():
                self._targets.points = targets[shown].astype(np.float32)
                self._grasp.points = _crosses(grasp[shown], 2 * NODE_SPHERE_RADIUS)
                self._grasp.colors = _flat(GRASP_RGB, self._grasp.points.shape)
                errors = np.stack([grasp[shown], targets[shown]], axis=1).astype(np.float32)
                self._errors.points = errors
                self._errors.colors = _flat(TARGET_RGB, errors.shape)
            for handle in (self._targets, self._grasp, self._errors):
                handle.visible = bool(shown.any())
            for handle, position, quat in zip(
                self._boxes, frame.box_positions, frame.box_orientations, strict=True
            ):
                handle.position = tuple(position)
                handle.wxyz = tuple(quat)
        self._time_text.content = self._time_line(frame, index, count)

    def _time_line(self, frame: Frame, index: int, count: int) -> str:
        forces = frame.member_forces
        worst = int(np.argmax(np.abs(forces))) if len(forces) else 0
        name = self.layout.member_names[worst]
        return (
            f"**t = {frame.time:.2f} s** · frame {index + 1} of {count}  \n"
            f"largest member force: {name} {forces[worst]:+.1f} N"
        )

    # --- controls ----------------------------------------------------------------------
    def _build_gui(self, live: bool) -> None:
        gui = self._server.gui
        layout = self.layout
        gui.configure_theme(show_share_button=False, control_width="medium")
        gui.add_markdown(
            f"**{layout.name}**: {len(layout.node_names)} nodes, {len(layout.member_names)} members"
        )
        self._time_text = gui.add_markdown("no frame yet")
        self._play_button = gui.add_button("Play")
        self._play_button.on_click(lambda _: self.play(not self._playing))
        self._slider = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
        self._slider.on_update(self._on_slider)
        self._speed = gui.add_dropdown("Speed (x real time)", SPEEDS, initial_value="1")
        self._follow_box = gui.add_checkbox("Follow live", initial_value=live, visible=live)
        self._follow_box.on_update(self._on_follow)
        scale = self.force_scale
        gui.add_markdown("**Member force** (load cells)")
        gui.add_image(colour_scale_image(scale), format="png")
        gui.add_markdown(
            f"tension −{scale:g} N ← grey 0 → +{scale:g} N compression  \n"
            "green ◆ target · orange ✚ measured grasp point, a line between them"
        )

    def _on_slider(self, event: Any) -> None:
        if event.client_id is None:  # the viewer's own update of the slider
            return
        with self._lock:
            if not self._frames:
                return
            self._index = min(int(self._slider.value), len(self._frames) - 1)
            self._play_time = self._times[self._index]
            self._follow = False

    def _on_follow(self, event: Any) -> None:
        if event.client_id is None:
            return
        with self._lock:
            self._follow = bool(self._follow_box.value)
            if self._follow and self._frames:
                self._index = len(self._frames) - 1
                self._playing = False

    def _loop(self) -> None:
        period = 1.0 / DRAW_RATE
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            elapsed, last = now - last, now
            with self._lock:
                if not self._frames:
                    continue
                count = len(self._frames)
                if self._playing:
                    self._play_time += elapsed * float(self._speed.value)
                    index = int(np.searchsorted(self._times, self._play_time, side="right")) - 1
                    self._index = min(max(index, 0), count - 1)
                    if self._play_time >= self._times[-1]:
                        self._playing = False
                index, frame = self._index, self._frames[self._index]
                playing, follow = self._playing, self._follow
            if index != self._drawn:
                self._draw(frame, index, count)
            if self._slider.max != max(count - 1, 1):
                self._slider.max = max(count - 1, 1)
            self._slider.value = index  # a programmatic update: the callbacks ignore it
            self._play_button.label = "Pause" if playing else "Play"
            self._follow_box.value = follow
            with self._lock:
                self._drawn = index
