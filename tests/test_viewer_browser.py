"""The viewer in a real browser: headless Chromium's pixels show each member in its force colour.

The camera is set here; each member's pixels are looked up where that camera
projects it (a pinhole projection computed in this test, not by the viewer), and
must have the colour of its force, as the browser draws it. Then one member's
force changes sign in a live run and its pixels turn from red to blue.
"""

from __future__ import annotations

import time

import numpy as np
from browser import Chromium

from vtt.colors import force_colors
from vtt.truss.library import configuration
from vtt.viewer.frames import Frame, Layout
from vtt.viewer.server import TrussViewer, displayed_rgb

#: Largest difference per channel between a member's pixel and its colour [0-255]. The
#: line's centre is drawn in the flat colour; the slack covers antialiasing.
TOLERANCE = 12

#: How long the page may take to connect and draw a change [s].
PAGE_TIMEOUT = 45.0

CAMERA_POSITION = np.array([1.5, -1.5, 3.0])  # above: no member crosses another on the screen
CAMERA_FOV = np.radians(50.0)


def project(points: np.ndarray, look_at: np.ndarray, width: float, height: float) -> np.ndarray:
    """Pixel (x, y) of world ``points`` (..., 3) seen by the test's camera, +z up."""
    forward = look_at - CAMERA_POSITION
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = points - CAMERA_POSITION
    depth = relative @ forward
    tan_half = np.tan(CAMERA_FOV / 2)
    ndc_x = (relative @ right) / (depth * tan_half * width / height)
    ndc_y = (relative @ up) / (depth * tan_half)
    return np.stack([(ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height], axis=-1)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def sample_points(ends: np.ndarray, width: int, height: int) -> dict[int, list[np.ndarray]]:
    """Points along each projected member (M, 2, 2) [px], clear of other members, the
    nodes' labels and the page's panels (the controls top right, a notice top left)."""
    samples: dict[int, list[np.ndarray]] = {}
    for i, (a, b) in enumerate(ends):
        for s in np.linspace(0.3, 0.7, 9):
            p = a + s * (b - a)
            x, y = p
            if not (10 <= x < width - 10 and 10 <= y < height - 10):
                continue
            if (x > width - 360 and y < 360) or (x < 330 and y < 170):
                continue
            others = [_segment_distance(p, c, d) for j, (c, d) in enumerate(ends) if j != i]
            if min(others) > 14:
                samples.setdefault(i, []).append(p)
    return samples


def pixel_near(image: np.ndarray, point: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """The pixel within 2 px of ``point`` closest in colour to ``expected``."""
    x, y = (int(round(v)) for v in point)
    patch = image[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3).astype(int)
    return patch[np.argmin(np.abs(patch - expected).max(axis=1))]


def expected_colours(forces: np.ndarray) -> np.ndarray:
    """Each member's colour as the browser draws it, 0-255."""
    return 255 * displayed_rgb(force_colors(forces)[:, :3])


def mismatches(image, samples, colours) -> list[str]:
    wrong = []
    for i, points in samples.items():
        for p in points:
            got = pixel_near(image, p, colours[i])
            if np.abs(got - colours[i]).max() > TOLERANCE:
                wrong.append(
                    f"member {i} at {np.round(p)}: {got} instead of {np.round(colours[i])}"
                )
    return wrong


def wait_for_colours(browser: Chromium, samples, colours) -> tuple[np.ndarray, list[str]]:
    deadline = time.monotonic() + PAGE_TIMEOUT
    while True:
        image = browser.screenshot()
        wrong = mismatches(image, samples, colours)
        if not wrong or time.monotonic() > deadline:
            return image, wrong
        time.sleep(0.5)


def test_members_appear_in_their_force_colour_where_the_camera_projects_them():
    truss = configuration("tetrahedron")
    P = truss.positions
    forces = np.array([30.0, -30.0, 12.0, -12.0, 0.0, 25.0])[: truss.num_members]
    assert len(forces) == truss.num_members
    layout = Layout.of_truss(truss)
    look_at = 0.5 * (P.min(axis=0) + P.max(axis=0))
    empty = np.zeros((0, 3))
    with TrussViewer(layout, live=True) as viewer:
        camera = viewer.server.initial_camera
        camera.position = tuple(CAMERA_POSITION)
        camera.look_at = tuple(look_at)
        camera.fov = float(CAMERA_FOV)
        viewer.append(Frame(0.0, P, forces, empty, empty, empty, np.zeros((0, 4))))
        assert viewer.wait_drawn()
        with Chromium(900, 700) as browser:
            browser.open(viewer.url)
            left, top, width, height = browser.run(
                "const r = document.querySelector('canvas').getBoundingClientRect();"
                "return [r.left, r.top, r.width, r.height];"
            )
            assert (left, top) == (0, 0) and width > 400 and height > 400
            ends = project(P[truss.member_nodes], look_at, width, height)
            samples = sample_points(ends, int(width), int(height))
            assert len(samples) == truss.num_members, "every member must be visible"

            colours = expected_colours(forces)
            image, wrong = wait_for_colours(browser, samples, colours)
            assert not wrong, "\n".join(wrong)
            # Where no member is, the pixels are not any member's colour: the
            # colours found are the members', not the page's.
            corner = image[height // 2 - 5 : height // 2 + 5, 5:15].reshape(-1, 3).astype(int)
            assert np.abs(corner[:, None, :] - colours[None, :, :]).max(axis=2).min() > TOLERANCE

            # A live change: member 0 goes from compression (red) to tension (blue).
            changed = forces.copy()
            changed[0] = -30.0
            viewer.append(Frame(0.02, P, changed, empty, empty, empty, np.zeros((0, 4))))
            assert viewer.wait_drawn()
            new_colours = expected_colours(changed)
            image, wrong = wait_for_colours(browser, samples, new_colours)
            assert not wrong, "\n".join(wrong)
            red, blue = colours[0], new_colours[0]
            assert red[0] > red[2] + 100 and blue[2] > blue[0] + 100
            assert np.abs(red - blue).max() > 100  # the change is one the test can see
