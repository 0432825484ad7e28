"""The README's Python example runs as written, on the calibrated twin."""

import re
from pathlib import Path

import numpy as np

from vtt.core.recorder import Recording
from vtt.experiments.common import calibrated_params

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_example_runs_on_the_calibrated_twin(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    example = next(b for b in blocks if "calibrated_twin" in b)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(example, str(README), "exec"), namespace)
    backend = namespace["backend"]
    fitted = calibrated_params()
    assert backend.params.plant.actuator == fitted.plant.actuator
    assert np.allclose(backend.plant.scene.member_frictionloss, fitted.member_frictionloss)
    recording = Recording.load(tmp_path / "run.npz")
    assert recording["time"].shape == (500,) and recording.column("F_cmd").unit == "N"
    # n3 pushes 20 N in +x on nothing: eq. (6) settles where k_pos (P_des - P) cancels
    # F_des, 20 N / 300 N/m = 6.7 cm out along +x (less what friction holds back)
    moved = recording["node_positions"][-1, 3] - namespace["truss"].positions[3]
    assert 0.03 < moved[0] < 0.08 and abs(moved[1]) < 0.02
