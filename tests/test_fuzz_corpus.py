"""The protocol fuzzer (benchmarks/fuzz_protocol.py): every input it ever found failing,
saved in tests/fuzz_corpus/, is replayed and must pass; a short seeded run finds no
crash and gets frames through every stage (framing, CRC, HMAC, decode, firmware)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "fuzz_protocol", ROOT / "benchmarks" / "fuzz_protocol.py"
)
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)
ENTRIES = sorted((ROOT / "tests" / "fuzz_corpus").glob("*.json"))


def test_the_corpus_holds_the_inputs_that_failed():
    assert ENTRIES, "tests/fuzz_corpus/ is empty"
    for path in ENTRIES:
        entry = json.loads(path.read_text())
        assert entry["reason"] and entry["window"] and entry["inputs"] > 0


@pytest.mark.parametrize("path", ENTRIES, ids=lambda path: path.stem)
def test_every_input_that_once_failed_now_passes(path):
    assert fuzz.replay(json.loads(path.read_text())) == []


def test_a_seeded_run_finds_no_crash_and_reaches_every_stage():
    with fuzz.Fuzzer(seed=0, save=False) as fuzzer:
        fuzzer.run(4000, progress=False)
    assert fuzzer.crashes == []
    for stage in fuzz.STAGES:  # past each stage, and refused at each
        passed, reached = fuzzer.stages.passed[stage], fuzzer.stages.reached[stage]
        assert 0.05 * fuzzer.inputs < passed < reached, stage
