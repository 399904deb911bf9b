"""The identification command line: simulate a log, identify it, refuse bad data with the right exit status."""

import subprocess
import sys

import pytest

from autopilot.config import HEU3
from autopilot.identify_cli import main


def test_maneuver_then_identify_through_python_m_autopilot(tmp_path):
    log = tmp_path / "zigzag.csv"
    made = subprocess.run(
        [sys.executable, "-m", "autopilot", "maneuver", "zigzag", "--K", str(HEU3.K), "--T", str(HEU3.T),
         "--out", str(log), "--seed", "3"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert "601 samples" in made.stdout
    found = subprocess.run([sys.executable, "-m", "autopilot", "identify", str(log)],
                           capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert found.returncode == 0, found.stderr
    fields = {line[:12].strip(): line[12:] for line in found.stdout.splitlines()}
    assert abs(float(fields["K"].split()[0]) / HEU3.K - 1) < 0.05
    assert abs(float(fields["T"].split()[0]) / HEU3.T - 1) < 0.05
    assert fields["method"] == "output-error least-squares fit"


def test_turning_circle_and_paper_methods(tmp_path, capsys):
    turn, zig = tmp_path / "turn.csv", tmp_path / "zig.csv"
    assert main(["maneuver", "turning-circle", "--K", "0.2", "--T", "3", "--out", str(turn), "--noise-deg", "0"]) == 0
    assert main(["maneuver", "zigzag", "--K", "0.2", "--T", "3", "--out", str(zig), "--noise-deg", "0"]) == 0
    capsys.readouterr()
    assert main(["identify", str(turn), "--method", "turning-circle"]) == 0
    assert "not observable" in capsys.readouterr().out
    assert main(["identify", str(zig), "--method", "paper", "--turning", str(turn)]) == 0
    assert "paper eq. 23-27" in capsys.readouterr().out


def test_unidentifiable_and_unreadable_logs(tmp_path, capsys):
    flat = tmp_path / "flat.csv"
    flat.write_text("time_s,heading_deg,rudder_deg\n" + "".join(f"{k / 10},0,0\n" for k in range(100)))
    assert main(["identify", str(flat)]) == 1
    assert "cannot identify (NO_EXCITATION)" in capsys.readouterr().err
    broken = tmp_path / "broken.csv"
    broken.write_text("time_s,heading_deg,rudder_deg\n0,0,0\n0.1,zero,0\n")
    assert main(["identify", str(broken)]) == 2
    assert "broken.csv:3: heading_deg: 'zero' is not a number" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "missing.csv")]) == 2
    assert "cannot read" in capsys.readouterr().err
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"time_s,heading_deg,rudder_deg\n\xf0\x28\x8c\x28\n")
    assert main(["identify", str(binary)]) == 2
    assert "binary.csv: not a text CSV file (byte 30 is not UTF-8)" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["maneuver", "zigzag", "--K", "1", "--T", "-1", "--out", "x.csv"], "argument --T: must be positive, got '-1'"),
    (["maneuver", "zigzag", "--K", "nan", "--T", "1", "--out", "x.csv"], "argument --K: must be finite, got 'nan'"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--duration", "0.05"],
     "--duration 0.05 s must be longer than --dt 0.1 s"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--duration", "1e9"],
     "--duration 1e+09 s at --dt 0.1 s is 1e+10 samples, at most 1,000,000 are written"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--seed", "-1"],
     "argument --seed: must be zero or more, got '-1'"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--seed", "1.5"],
     "argument --seed: not an integer: '1.5'"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--rudder-deg", "120"],
     "argument --rudder-deg: must be below 90 degrees, got '120'"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--dt", "0"], "--dt: must be positive"),
    (["maneuver", "zigzag", "--K", "1", "--T", "1", "--out", "x.csv", "--noise-deg", "nan"], "must be finite"),
])  # fmt: skip
def test_bad_arguments_are_named(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse refuses the value itself
        status = exc.code
    assert status == 2
    assert message in capsys.readouterr().err
