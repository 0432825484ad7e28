"""Pictures: members coloured by force, videos of recorded runs, a clear error without GL."""

import mujoco
import numpy as np
import pytest
import sim_scenes as S

from vtt.errors import SimulationError
from vtt.sim import mjcf, render
from vtt.sim.scene import Scene

WIDTH, HEIGHT = 200, 150


@pytest.fixture
def tetra():
    scene = Scene(S.tetrahedron())
    model = mjcf.build_model(scene)
    data = mujoco.MjData(model)
    mjcf.reset(model, data, scene)
    index = mjcf.SceneIndex.of(model, scene)
    try:
        renderer = render.TrussRenderer(model, index, WIDTH, HEIGHT)
    except SimulationError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")
    with renderer:
        yield model, data, index, renderer


def red_pixels(image):
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 150) & (g < 60) & (b < 60)))


def blue_pixels(image):
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.sum((b > 150) & (r < 60) & (g < 90)))


def test_snapshot_shows_a_compressed_member_in_red_and_a_stretched_one_in_blue(tetra):
    model, data, index, renderer = tetra
    unstressed = renderer.snapshot(data)
    assert unstressed.shape == (HEIGHT, WIDTH, 3) and unstressed.std() > 10  # not blank
    assert red_pixels(unstressed) == 0 and blue_pixels(unstressed) == 0

    data.act[index.member_actuators[3]] += 0.002  # m03: 40 N compression
    data.act[index.member_actuators[5]] -= 0.002  # m23: 40 N tension
    mujoco.mj_forward(model, data)
    assert index.member_forces(data)[3] > 0 > index.member_forces(data)[5]
    loaded = renderer.snapshot(data)
    assert red_pixels(loaded) > 20 and blue_pixels(loaded) > 20
    # The model's own colours are left as they were.
    np.testing.assert_allclose(model.tendon_rgba[:, :3], 0.55)


def test_png_and_gif_of_a_recorded_run(tetra, tmp_path):
    import imageio.v3 as iio

    model, data, index, renderer = tetra
    png = renderer.save_png(data, tmp_path / "snap.png")
    assert iio.imread(png).shape == (HEIGHT, WIDTH, 3)
    states = []
    for _ in range(3):
        index.set_extension_rates(data, [0, 0, 0, 0.05, 0, 0])
        mujoco.mj_step(model, data, 20)
        states.append(render.physics_state(model, data))
    gif = renderer.write_video(states, tmp_path / "run.gif", fps=10)
    assert iio.imread(gif, index=None).shape[0] == 3
    with pytest.raises(SimulationError, match="must end in .gif or .mp4"):
        renderer.write_video(states, tmp_path / "run.avi")
    with pytest.raises(SimulationError, match="expected a physics state"):
        renderer.write_video([np.zeros(3)], tmp_path / "bad.gif")


def test_missing_opengl_gives_an_error_naming_the_system_library(monkeypatch):
    scene = Scene(S.tetrahedron())
    model = mjcf.build_model(scene)
    index = mjcf.SceneIndex.of(model, scene)

    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(SimulationError, match="apt-get install libosmesa6.*MUJOCO_GL=osmesa"):
        render.TrussRenderer(model, index)


def test_image_larger_than_the_offscreen_buffer_is_refused():
    scene = Scene(S.tetrahedron())
    model = mjcf.build_model(scene)
    with pytest.raises(SimulationError, match="within the offscreen buffer 1280x960"):
        render.TrussRenderer(model, mjcf.SceneIndex.of(model, scene), 4000, 3000)
