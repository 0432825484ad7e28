"""Pictures of the digital twin: PNG snapshots and GIF/MP4 videos from MuJoCo's offscreen renderer.

Members are drawn coloured by their force (:func:`vtt.colors.force_colors`): grey at
zero, turning red in compression (lambda > 0) and blue in tension, saturated at
``force_scale`` newtons. On a Linux machine without a display, ``vtt.sim`` selects
OSMesa (``MUJOCO_GL=osmesa``) before MuJoCo is first imported; an explicit
``MUJOCO_GL`` is respected.

Record a run with :func:`physics_state` after each control tick, then hand the list
to :meth:`TrussRenderer.write_video`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import mujoco
import numpy as np

from vtt.colors import FORCE_SCALE, check_force_scale, force_colors
from vtt.errors import SimulationError, require
from vtt.sim.mjcf import SceneIndex, build_model
from vtt.sim.scene import Scene

_STATE = mujoco.mjtState.mjSTATE_PHYSICS


def physics_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """A copy of the physics state (time, qpos, qvel, act) to record for a video."""
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    return state


def _use_chosen_gl_backend() -> None:
    """Honour ``MUJOCO_GL=osmesa`` even when ``mujoco`` was imported before ``vtt.sim`` set it.

    MuJoCo picks its GL context class when first imported; a script that imports
    ``mujoco`` before ``vtt.sim`` on a headless machine would get GLFW, which cannot
    open a window there. The Renderer looks the class up when it is built, so
    pointing it at OSMesa is enough.
    """
    if os.environ.get("MUJOCO_GL") != "osmesa":
        return
    try:
        from mujoco.osmesa import GLContext
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return  # the error raised when the Renderer is built says what to install
    gl_context.GLContext = GLContext


def _no_gl_error(exc: BaseException) -> SimulationError:
    backend = os.environ.get("MUJOCO_GL", "")
    if backend in ("", "osmesa"):
        hint = (
            "MuJoCo offscreen rendering needs OSMesa: apt-get install libosmesa6 "
            "(and PyOpenGL), and MUJOCO_GL=osmesa set before mujoco is first imported"
        )
    elif backend == "egl":
        hint = "MUJOCO_GL=egl needs an EGL driver: apt-get install libegl1 libgl1-mesa-dri"
    else:
        hint = f"MUJOCO_GL={backend} needs a display; on a headless machine use MUJOCO_GL=osmesa"
    return SimulationError(f"cannot open an OpenGL context for rendering ({exc}). {hint}")


class TrussRenderer:
    """Offscreen renderer of one compiled scene; use as a context manager.

    Args:
        model: The scene's model (from :func:`vtt.sim.mjcf.build_model`).
        index: The scene's :class:`~vtt.sim.mjcf.SceneIndex`.
        width, height: Image size [px], at most the model's offscreen buffer (1280x960).
        force_scale: Member force drawn fully red / blue [N].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        index: SceneIndex,
        width: int = 640,
        height: int = 480,
        force_scale: float = FORCE_SCALE,
    ) -> None:
        limit = (model.vis.global_.offwidth, model.vis.global_.offheight)
        if not (0 < width <= limit[0] and 0 < height <= limit[1]):
            raise SimulationError(
                f"image size {width}x{height} px must be within the offscreen buffer "
                f"{limit[0]}x{limit[1]} px"
            )
        self._model = model
        self._index = index
        self._force_scale = check_force_scale(force_scale)
        self._data = mujoco.MjData(model)
        _use_chosen_gl_backend()
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # MuJoCo raises FatalError, ImportError or RuntimeError
            raise _no_gl_error(exc) from exc
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = 120.0, -20.0
        self._framed = False

    def __enter__(self) -> TrussRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._renderer.close()

    def frame(self, data: mujoco.MjData) -> None:
        """Aim the camera at the nodes of ``data`` so the whole truss is in view."""
        P = self._index.node_positions(data)
        low, high = P.min(axis=0), P.max(axis=0)
        self.camera.lookat[:] = 0.5 * (low + high)
        self.camera.distance = 1.6 * max(float(np.linalg.norm(high - low)), 0.5)
        self._framed = True

    def snapshot(self, data: mujoco.MjData) -> np.ndarray:
        """The scene in state ``data`` as an RGB image, shape (height, width, 3), uint8."""
        if not self._framed:
            self.frame(data)
        model = self._model
        tendons = self._index.member_tendons
        saved = model.tendon_rgba[tendons].copy()
        model.tendon_rgba[tendons] = force_colors(
            self._index.member_forces(data), self._force_scale
        )
        try:
            self._renderer.update_scene(data, camera=self.camera)
            return self._renderer.render().copy()
        finally:
            model.tendon_rgba[tendons] = saved

    def save_png(self, data: mujoco.MjData, path: str | Path) -> Path:
        """Write a PNG snapshot of ``data`` to ``path``."""
        imageio = require("imageio.v3", "viz")
        path = Path(path)
        imageio.imwrite(path, self.snapshot(data))
        return path

    def write_video(
        self, states: Iterable[np.ndarray], path: str | Path, fps: float = 30.0
    ) -> Path:
        """Write a recorded run (states from :func:`physics_state`) as ``.gif`` or ``.mp4``."""
        imageio = require("imageio", "viz")
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".gif", ".mp4"):
            raise SimulationError(f"video path must end in .gif or .mp4, got '{path.name}'")
        if not fps > 0:
            raise SimulationError(f"fps must be > 0, got {fps!r}")
        size = mujoco.mj_stateSize(self._model, _STATE)
        data = self._data
        options = {"fps": fps} if suffix == ".mp4" else {"duration": 1.0 / fps, "loop": 0}
        count = 0
        with imageio.get_writer(path, **options) as writer:
            for state in states:
                state = np.asarray(state, dtype=float)
                if state.shape != (size,):
                    raise SimulationError(
                        f"frame {count} has {state.size} values, expected a physics state of "
                        f"{size} (record with vtt.sim.render.physics_state)"
                    )
                mujoco.mj_setState(self._model, data, state, _STATE)
                mujoco.mj_forward(self._model, data)
                writer.append_data(self.snapshot(data))
                count += 1
        if count == 0:
            raise SimulationError("no states to render: the recorded run is empty")
        return path


def render_states(
    scene: Scene,
    states: Sequence[np.ndarray],
    stem: Path,
    hidden: Sequence[str] = (),
    size: tuple[int, int] = (480, 360),
) -> list[Path]:
    """PNGs ``<stem>_<k>.png`` of the physics states ``states`` of ``scene`` (recorded by
    :func:`physics_state`, or a backend's ``scene.snapshot()``), framed on the first;
    ``hidden``: objects drawn invisible (a stand taken away); ``size`` in [px]."""
    model = build_model(scene)
    for name in hidden:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid >= 0:
            model.geom_rgba[gid, 3] = 0.0
    index = SceneIndex.of(model, scene)
    data = mujoco.MjData(model)
    paths = []
    stem.parent.mkdir(parents=True, exist_ok=True)
    with TrussRenderer(model, index, *size) as renderer:
        for k, state in enumerate(states):
            mujoco.mj_setState(model, data, np.asarray(state, float), _STATE)
            mujoco.mj_forward(model, data)
            if k == 0:
                renderer.frame(data)
            paths.append(renderer.save_png(data, stem.with_name(f"{stem.name}_{k}.png")))
    return paths
