"""`gaitid demo` and `gaitid analyze` as lab scripts call them (real subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"


def gaitid(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "app.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_demo_then_analyze_writes_result_json_and_csv(tmp_path):
    demo = tmp_path / "demo.c3d"
    r = gaitid("demo", "--out", str(demo))
    assert r.returncode == 0, r.stderr
    out = tmp_path / "result.json"
    r = gaitid("analyze", str(demo), "--filter", "none", "--out", str(out), "--csv", str(tmp_path / "csv"))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["schema"] == "gaitid.result/1"
    assert doc["subject"] == {"mass_kg": 70.0, "height_m": pytest.approx(1.75)}
    assert doc["provenance"]["filter"]["method"] == "none"
    left = doc["sides"]["left"]
    assert set(left["moments_nm_per_kg"]) == {"hip", "knee", "ankle"}
    assert len(left["moments_nm_per_kg"]["knee"]) == len(doc["time_s"])
    assert left["events"]["foot_strike_s"]
    header = (tmp_path / "csv" / "result.csv").read_text().splitlines()[0]
    assert "left_knee_moment_sagittal_nm_per_kg" in header
    assert "knee_angle_l_moment" in (tmp_path / "csv" / "moments.sto").read_text()


def test_analyze_overrides_mass_and_plates(tmp_path):
    out = tmp_path / "r.json"
    r = gaitid("analyze", str(DATA / "PiGKad_Motion.c3d"), "--mass", "80", "--plates", "1=right,2=unusable",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["subject"]["mass_kg"] == 80.0
    assert doc["provenance"]["plates"] == {"1": "right", "2": "unusable"}
    # the left foot stands on plate 2, now unusable: no valid left moment in its stance
    assert not all(doc["sides"]["left"]["moment_valid"])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--plates", "1=middle"], "plates"),
        (["--mass", "-5"], "mass_kg"),
        (["--cutoff", "0"], "cutoff_hz"),
    ],
)
def test_bad_options_exit_2_naming_the_problem(tmp_path, args, needle):
    r = gaitid("analyze", str(DATA / "PiGKad_Motion.c3d"), *args, "--out", str(tmp_path / "r.json"))
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "r.json").exists()


def test_not_a_c3d_exits_2(tmp_path):
    bad = tmp_path / "notes.c3d"
    bad.write_bytes(b"this is not a c3d file" * 40)
    r = gaitid("analyze", str(bad), "--out", str(tmp_path / "r.json"))
    assert r.returncode == 2
    assert "invalid_c3d" in r.stderr
