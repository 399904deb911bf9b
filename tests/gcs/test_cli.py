"""``python -m gcs`` as a real process against the simulator process over real UDP: every sub-command, exit
status 0 only on success, one-line reasons on stderr."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from gcs import cli
from gcs.mission_files import load_mission
from tests.harness import REPO_ROOT, free_udp_port, start_sim, wait_until

MISSIONS = REPO_ROOT / "tests" / "fixtures" / "missions"
KEY_TEXT = "correct horse battery staple"  # a passphrase key file, as MAVProxy's `signing setup`


def gcs(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gcs", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout_s,
        stdin=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.fixture(scope="module")
def url():
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, home=(45.7745, 126.678)):
        yield f"udpout:127.0.0.1:{port}"


def ok(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 0, result.stderr
    return result.stdout


def failed(result: subprocess.CompletedProcess, command: str) -> str:
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"{command}: ")
    return lines[0]


def test_status_prints_one_line_of_state(url):
    out = ok(gcs("--connect", url, "status"))
    # the boat drifts in HOLD in the simulator's default current and wind: its position is near home, not at it
    line = re.match(r"sys 1 connected HOLD disarmed (-?\d+\.\d{7}),(-?\d+\.\d{7}) ", out)
    assert line, out
    assert float(line[1]) == pytest.approx(45.7745, abs=5e-4) and float(line[2]) == pytest.approx(126.678, abs=5e-4)
    assert "gps 3D_FIX" in out


def test_watch_is_bounded_and_speaks_json(url):
    lines = ok(gcs("--connect", url, "watch", "--count", "3", "--interval", "0.1", "--json")).splitlines()
    assert len(lines) == 3
    states = [json.loads(line) for line in lines]
    assert all(s["system_id"] == 1 and s["mode"] == "HOLD" for s in states)
    assert states[-1]["lat_deg"] == pytest.approx(45.7745, abs=1e-4)


def test_upload_download_clear_round_trip(url, tmp_path):
    source = MISSIONS / "missionplanner-square.waypoints"
    expected = load_mission(source)
    out = ok(gcs("--connect", url, "upload", str(source)))
    assert out.startswith(f"uploaded {len(expected.items)} items to vehicle 1") and "verified" in out
    target = tmp_path / "back.plan"
    ok(gcs("--connect", url, "download", str(target)))
    back = load_mission(target)
    assert len(back.items) == len(expected.items)
    assert [(i.command, round(i.x, 6), round(i.y, 6)) for i in back.mission_items] == [
        (i.command, round(i.x, 6), round(i.y, 6)) for i in expected.mission_items
    ]
    assert ok(gcs("--connect", url, "clear")).startswith("cleared the mission of vehicle 1")
    ok(gcs("--connect", url, "download", str(tmp_path / "empty.waypoints")))
    assert len(load_mission(tmp_path / "empty.waypoints").mission_items) == 0


def test_plan_upload_sends_mission_fence_and_rally_and_download_out_writes_all_three(url, tmp_path):
    source = REPO_ROOT / "tests" / "gcs" / "fixtures" / "fence-rally.plan"
    expected = load_mission(source)
    out = ok(gcs("--connect", url, "upload", str(source)))
    assert out.startswith(f"uploaded {len(expected.items)} items to vehicle 1") and "verified" in out
    assert out.rstrip().endswith(", 5 fence items, 2 rally points"), out
    target = tmp_path / "back.plan"
    out = ok(gcs("--connect", url, "download", "--out", str(target)))
    assert "1 fence polygons, 1 circles, 2 rally points" in out
    back = load_mission(target)
    assert [p.inclusion for p in back.fence.polygons] == [True] and [c.radius_m for c in back.fence.circles] == [15.5]
    assert [(round(r.lat_deg, 6), round(r.lon_deg, 6)) for r in back.rally] == [
        (round(r.lat_deg, 6), round(r.lon_deg, 6)) for r in expected.rally
    ]
    assert len(back.items) == len(expected.items)


def test_fence_on_and_off_and_the_fence_in_the_state_line(url):
    ok(gcs("--connect", url, "upload", str(REPO_ROOT / "tests" / "gcs" / "fixtures" / "fence-rally.plan")))
    try:
        assert ok(gcs("--connect", url, "fence", "on")).startswith("fence on: accepted")
        assert re.search(r" fence (inside|BREACHED)( |$)", ok(gcs("--connect", url, "status")))
    finally:  # the module's other tests arm the boat: never leave them a fence
        assert ok(gcs("--connect", url, "fence", "off")).startswith("fence off: accepted")
    assert " fence disabled" in ok(gcs("--connect", url, "status"))


def test_a_plan_with_a_malformed_fence_is_refused_before_anything_is_sent(url, tmp_path):
    bad = tmp_path / "bad-fence.plan"
    text = (REPO_ROOT / "tests" / "gcs" / "fixtures" / "fence-rally.plan").read_text()
    bad.write_text(text.replace('"radius": 15.5', '"radius": -3'))
    line = failed(gcs("--connect", url, "upload", str(bad)), "upload")
    assert re.search(r"bad-fence\.plan:\d+: geoFence\.circles\[0\]\.circle\.radius: -3", line), line
    assert gcs("--connect", url, "download").returncode == 2  # neither FILE nor --out


def test_mode_arm_disarm_estop(url):
    assert ok(gcs("--connect", url, "mode", "MANUAL")).startswith("mode MANUAL: accepted")
    assert ok(gcs("--connect", url, "arm")).startswith("armed: accepted")
    assert ok(gcs("--connect", url, "disarm", "--force")).startswith("disarmed: accepted")
    out = ok(gcs("--connect", url, "estop"))
    assert "forced disarm: acknowledged" in out and "HOLD: acknowledged" in out


def test_param_list_get_set_and_refusal(url):
    table = dict(line.split(" ") for line in ok(gcs("--connect", url, "param")).splitlines())
    assert "WP_SPEED" in table and "FS_GCS_ENABLE" in table and len(table) > 30
    assert ok(gcs("--connect", url, "param", "WP_SPEED", "2.5")) == "WP_SPEED 2.5\n"
    assert ok(gcs("--connect", url, "param", "WP_SPEED")) == "WP_SPEED 2.5\n"
    line = failed(gcs("--connect", url, "param", "WP_SPEED", "99"), "param")
    assert line.startswith("param: WP_SPEED: vehicle kept 2.5 instead of 99")


def test_refused_start_exits_1_with_the_vehicles_reason(url):
    ok(gcs("--connect", url, "clear"))
    line = failed(gcs("--connect", url, "start"), "start")
    assert "MISSION_START: refused by vehicle: MAV_RESULT_" in line and "no mission" in line


def test_bad_mission_file_fails_before_anything_is_sent(url, tmp_path):
    ok(gcs("--connect", url, "upload", str(MISSIONS / "missionplanner-square.waypoints")))
    bad = tmp_path / "bad.waypoints"
    bad.write_text(
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t45.0\t126.0\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnan\t126.0\t5\t1\n"
    )
    line = failed(gcs("--connect", url, "upload", str(bad)), "upload")
    assert str(bad) in line and ":3:" in line  # names the file and the line
    # the vehicle kept its previous mission
    kept = tmp_path / "kept.waypoints"
    ok(gcs("--connect", url, "download", str(kept)))
    assert len(load_mission(kept).items) == len(load_mission(MISSIONS / "missionplanner-square.waypoints").items)


def test_unknown_mode_lists_the_valid_ones(url):
    line = failed(gcs("--connect", url, "mode", "FLY"), "mode")
    assert "unknown mode 'FLY': Rover modes are MANUAL" in line


def test_no_vehicle_is_a_one_line_timeout():
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    line = failed(gcs("--connect", url, "--timeout", "0.5", "status"), "status")
    assert line == f"status: no HEARTBEAT from any vehicle on {url} within 0.5 s"


def test_bad_usage_exits_2():
    assert gcs("fly").returncode == 2  # the real process, once; the flag checks below run in-process


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["watch", "--count", "0"], "argument --count: must be >= 1, got 0"),
        (["--sysid", "0", "status"], "argument --sysid: a MAVLink system id is 1..255, got 0"),
        (["--sysid", "x", "status"], "argument --sysid: not an integer: 'x'"),
        (["--timeout", "x", "status"], "argument --timeout: not a number: 'x'"),
        (["--timeout", "inf", "status"], "argument --timeout: must be a finite number > 0, got inf"),
        (["--timeout", "nan", "status"], "argument --timeout: must be a finite number > 0, got nan"),
        (["upload"], "the following arguments are required: FILE"),
        (["mode"], "the following arguments are required: NAME"),
        (["param", "WP_SPEED", "inf"], "argument VALUE: must be a finite number, got inf"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_bad_flags_exit_2_naming_the_argument(argv, text, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2 and text in capsys.readouterr().err


@pytest.mark.parametrize("command", [None, *cli._ACTIONS])
def test_every_help_describes_its_command(command, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"] if command is None else [command, "--help"])
    text = capsys.readouterr().out
    assert info.value.code == 0
    if command is None:
        assert all(name in text for name in cli._ACTIONS) and "exit status: 0 success; 1 failure" in text
    else:
        description = text.split("\n\n")[1]
        assert description.endswith(".") and len(description) > 12, text  # a sentence, not just the usage line


def test_an_unexpected_error_is_still_one_line_and_status_1(monkeypatch, capsys):
    def broken(_args):
        raise RuntimeError("something\nunforeseen")

    monkeypatch.setattr(cli, "_prepare", broken)
    assert cli.main(["status"]) == 1
    assert capsys.readouterr().err == "status: internal error: RuntimeError: something unforeseen\n"


def test_tlog_records_the_session(url, tmp_path):
    tlog = tmp_path / "session.tlog"
    ok(gcs("--connect", url, "--tlog", str(tlog), "watch", "--count", "2", "--interval", "0.2"))
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    types = set()
    while (msg := log.recv_match()) is not None:
        types.add(msg.get_type())
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= types


def test_signed_vehicle_obeys_only_the_key(tmp_path):
    key = tmp_path / "key.txt"
    key.write_text(KEY_TEXT + "\n")
    port = free_udp_port()
    with start_sim([f"udpin:127.0.0.1:{port}"], speedup=5.0, extra_args=["--signing-key", str(key)]):
        url = f"udpout:127.0.0.1:{port}"
        assert ok(gcs("--connect", url, "--signing-key", str(key), "mode", "MANUAL")).startswith("mode MANUAL")
        line = failed(gcs("--connect", url, "mode", "HOLD"), "mode")  # unsigned: the vehicle ignores us
        assert "no COMMAND_ACK after" in line and "signing is the likely cause" in line, line
        other = tmp_path / "other.txt"
        other.write_text("another passphrase\n")
        line = failed(gcs("--connect", url, "--signing-key", str(other), "status"), "status")  # a wrong key
        assert "no HEARTBEAT" in line and "the key is likely wrong" in line, line
        missing = failed(gcs("--connect", url, "--signing-key", str(tmp_path / "nope.key"), "status"), "status")
        assert "nope.key" in missing


def test_ctrl_c_cancels_an_upload_and_says_what_the_vehicle_holds(url, tmp_path):
    import signal

    from pymavlink.dialects.v20 import ardupilotmega as M

    from gcs.files.model import MissionPlan
    from gcs.mission_files import plan_from_items, save_mission
    from tests.gcs.sim_fixtures import square_mission
    from tests.lossy_proxy import LinkImpairment, LossyProxy

    previous = MISSIONS / "missionplanner-square.waypoints"
    ok(gcs("--connect", url, "upload", str(previous)))
    big = tmp_path / "big.waypoints"
    save_mission(plan_from_items(square_mission(500)), big)
    assert isinstance(load_mission(big), MissionPlan)
    sim_port, proxy_port = int(url.rsplit(":", 1)[1]), free_udp_port()
    with LossyProxy(proxy_port, sim_port, LinkImpairment(drop=0.5), seed=3, lifetime_s=60) as proxy:  # a bad radio
        process = subprocess.Popen(
            [sys.executable, "-m", "gcs", "--connect", f"udpout:127.0.0.1:{proxy_port}", "upload", str(big)],
            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
        )  # fmt: skip
        # connected and into the transfer: the first items have gone out (datagrams alone were not enough: under
        # load the Ctrl-C came while the CLI was still connecting, and the upload went on; a gap left open)
        items = proxy.stats.to_forward.message_ids
        assert wait_until(lambda: items[M.MAVLINK_MSG_ID_MISSION_ITEM_INT] >= 10, 60.0)
        # the radio recovers as the user hits Ctrl-C: no loss, so the vehicle hears the cancel, but a long link's
        # 0.3 s each way, so the rest of the 500 items (sent a few per round trip) cannot all be through first
        proxy.set_impairment(LinkImpairment(reorder=1.0, reorder_delay_s=0.3))
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)  # a bound for two loaded cores; it ends within seconds
    assert process.returncode == 1, err
    assert err.strip().splitlines()[-1].startswith("upload: ")
    assert "cancelled" in err and "previous mission" in err
    kept = tmp_path / "kept.waypoints"
    ok(gcs("--connect", url, "download", str(kept)))
    assert len(load_mission(kept).items) == len(load_mission(previous).items)
