"""Campaigns (experiments.campaign): spec checks, bit-identical serial vs Ray (local and a real two-node cluster),
resume after a kill, failed runs kept, SITL fidelity against in-process.

Ray runs inside a loopback-only network namespace (``experiments.campaign.loopback``; docs/design/ray.md):
CI runs as root, where ``unshare`` works; these tests fail (not skip) if it does not. Every test here runs with a
temporary HOME and no Ray token variables (a local ``ray.init`` writes ~/.ray/auth_token): the two-node cluster makes
its own token, so no test depends on another or on the user's ~/.ray.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from experiments.campaign.driver import LOCAL_NODE, MAX_BATCH, batch_size, run_campaign
from experiments.campaign.loopback import loopback_command, loopback_missing
from experiments.campaign.metrics import polyline_distances, score
from experiments.campaign.ray_token import MODE_ENV, TOKEN_ENV, TOKEN_PATH_ENV, refused_message, token_source
from experiments.campaign.results import JOURNAL, read_journal
from experiments.campaign.run import execute
from experiments.campaign.spec import CampaignSpec, SpecError, load_spec
from sim.process import wait_until

REPO = Path(__file__).resolve().parents[2]
CLUSTER_HELPER = Path(__file__).with_name("campaign_cluster.py")

#: 24 short in-process runs: 4 controllers x 2 currents x 3 seeds, a gusty wind from a direction drawn per seed
SMALL = """
[campaign]
name = "small"
seeds = 3
controllers = ["mpc-recommended", "mpc-paper", "los-pid", "auto"]
max_duration_s = 120

[[mission]]
name = "short"
lawnmower = { legs = 2, length_m = 30.0, spacing_m = 20.0 }

[sea]
current_speed_m_s = [0.0, 0.3]
wind_speed_m_s = 5.0
gust_std_m_s = 1.0
wind_from_deg = { uniform = [0.0, 360.0] }
gps_noise_m = 0.2
heading_noise_deg = 0.5
"""


@pytest.fixture(scope="module", autouse=True)
def own_home(tmp_path_factory):
    """A temporary HOME without Ray token settings for this module and every process it starts."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(tmp_path_factory.mktemp("home")))
        for name in (TOKEN_ENV, TOKEN_PATH_ENV, MODE_ENV):
            mp.delenv(name, raising=False)
        yield


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}


def _in_loopback(argv: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    missing = loopback_missing()
    assert missing is None, f"Ray tests need a loopback-only namespace: {missing}"
    return subprocess.run(loopback_command(argv), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout_s, env=_env(), cwd=REPO)  # fmt: skip


def _campaign_cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "experiments", "campaign", *args]


def _rows(out: Path) -> dict[str, str]:
    """Journal rows by run id, as canonical JSON (compares NaN and inf too, bit for bit via repr)."""
    return {k: json.dumps(e["row"], sort_keys=True) for k, e in read_journal(out).items()}


@pytest.fixture(scope="module")
def small_spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="module")
def serial(small_spec, tmp_path_factory) -> tuple[CampaignSpec, dict[str, str]]:
    spec = load_spec(small_spec)
    out = tmp_path_factory.mktemp("serial")
    report = run_campaign(spec, out, use_ray=False, fmt="csv", plots=False, progress=None)
    assert report.ran == len(spec.runs) == 24 and report.failed == 0
    return spec, _rows(out)


def test_serial_campaign_rows_make_sense(serial):
    spec, rows = serial
    parsed = {k: json.loads(v) for k, v in rows.items()}
    assert set(parsed) == {r.run_id for r in spec.runs}
    # every controller of a seed and grid point met the same drawn sea; other seeds drew other winds
    winds = collections.defaultdict(set)
    for row in parsed.values():
        winds[(row["seed"], row["sea_index"])].add(row["wind_from_deg"])
    assert all(len(v) == 1 for v in winds.values())
    assert len({next(iter(v)) for v in winds.values()}) == 6
    recommended = [r for r in parsed.values() if r["controller"] == "mpc-recommended"]
    assert all(r["completed"] for r in recommended)
    assert all(0.0 < r["xte_rms_straight_m"] < 2.0 for r in recommended)


@dataclasses.dataclass(frozen=True)
class Resumed:
    out: Path
    recorded: int  # runs the killed serial campaign had recorded
    done: subprocess.CompletedProcess  # the campaign that resumed it on a local Ray


@pytest.fixture(scope="module")
def resumed_on_ray(serial, small_spec, tmp_path_factory) -> Resumed:
    """A serial campaign killed (SIGKILL) after its fourth run or so, a torn line appended to its journal as a kill in
    the middle of a write leaves it, then resumed on a local Ray: the one local Ray start of this module, for the
    resume test and for the bit-identical test (the rest of the runs, and all 24 again on the two-node cluster)."""
    spec, _expected = serial
    out = tmp_path_factory.mktemp("resumed")
    first = subprocess.Popen(_campaign_cli(str(small_spec), "--out", str(out), "--serial", "--quiet"),
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             env=_env(), cwd=REPO, start_new_session=True)  # fmt: skip
    journal = out / JOURNAL

    def lines() -> int:
        return journal.read_bytes().count(b"\n") if journal.exists() else 0

    try:
        assert wait_until(lambda: lines() >= 4 or first.poll() is not None, timeout_s=120)
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(30)
    recorded = lines()
    assert 4 <= recorded < len(spec.runs), f"{recorded} runs were recorded before the kill"
    with journal.open("a") as f:  # what a kill in the middle of a write leaves
        f.write('{"row": {"run_id": "short/nomoto/sea001/auto/seed3", "xte')
    done = _in_loopback(_campaign_cli(str(small_spec), "--out", str(out), "--num-cpus", "2"), timeout_s=240)
    assert done.returncode == 0, done.stderr[-3000:]
    return Resumed(out, recorded, done)


def test_ray_gives_bit_identical_results_to_serial(serial, resumed_on_ray):
    spec, expected = serial
    out, done = resumed_on_ray.out, resumed_on_ray.done
    assert f"24 runs ({resumed_on_ray.recorded} already done, " in done.stdout
    assert "24/24 runs" in done.stderr  # the progress bar
    on_ray = [e for e in read_journal(out).values() if e["node"] != LOCAL_NODE]
    assert len(on_ray) == len(spec.runs) - resumed_on_ray.recorded  # every run the serial one had not done
    assert _rows(out) == expected  # those Ray ran bit for bit as serially, the killed campaign's kept as they were
    assert (out / "xte_boxplot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the plots, after the runs
    import pyarrow.parquet as pq

    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["run_id"] for r in table] == [r.run_id for r in spec.runs]  # campaign order, whatever came back first
    for row in table:
        want = json.loads(expected[row["run_id"]])
        assert json.dumps(row, sort_keys=True) == json.dumps(want, sort_keys=True)
    summary = (out / "summary.md").read_text()
    assert "| current_speed_m_s=0.3 | mpc-recommended | 3 | 3/3 |" in summary


@pytest.fixture(scope="module")
def cluster(serial, small_spec, tmp_path_factory) -> tuple[dict, Path]:
    """One run of the two-node helper (a cluster with its own token): its JSON result and the good campaign's out."""
    out, refused = tmp_path_factory.mktemp("cluster") / "out", tmp_path_factory.mktemp("refused")
    done = _in_loopback([sys.executable, str(CLUSTER_HELPER), str(small_spec), str(out), str(refused)],
                        timeout_s=500)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(result["nodes"]) == 2, result
    assert result["stopped"] == [True, True]
    return result, out


def test_in_process_runs_go_to_ray_several_to_a_task_sitl_runs_one_by_one():
    assert batch_size(24, 2, "in-process") == 3  # four tasks per CPU
    assert batch_size(2000, 2, "in-process") == MAX_BATCH
    assert batch_size(5, 2, "in-process") == 1  # fewer runs than tasks wanted: one each
    assert batch_size(2000, 2, "sitl") == 1  # seconds each, a simulator process apiece


def test_two_node_ray_cluster_runs_tasks_on_both_nodes(serial, cluster):
    _spec, expected = serial
    result, out = cluster
    assert result.get("exit") == 0, result
    used = collections.Counter(e["node"] for e in read_journal(out).values())
    assert set(used) == set(result["nodes"]), used  # tasks ran on both nodes
    assert _rows(out) == expected  # and gave the same numbers as in this process


RAY_NATIVE_LOG = re.compile(r"^\[\d{4}-\d\d-\d\d [\d:,]+ [DIWE] \d+ \d+\] \S+\.cc:\d+: ")  # Ray's C++ log lines


@pytest.mark.parametrize("case", ["no_token", "wrong_token"])
def test_two_node_cluster_refuses_a_driver_without_its_token_in_one_line(cluster, case):
    result, _out = cluster
    refused = result[case]
    assert refused["exit"] == 2, refused
    assert "Traceback" not in refused["stderr"], refused["stderr"]
    ours = [line for line in refused["stderr"].splitlines() if not RAY_NATIVE_LOG.match(line)]
    assert len(ours) == 1, refused["stderr"]  # nothing else: no progress bar, no Python log or traceback
    address = result["address"]
    if case == "no_token":
        assert f"the Ray cluster at {address} needs its authentication token, and " in ours[0]
        assert "/.ray/auth_token has none" in ours[0]
    else:
        assert f"refused this machine's token, from {result['wrong_token_path']} (RAY_AUTH_TOKEN_PATH)" in ours[0]
    assert ours[0].startswith("python -m experiments campaign: error: the Ray cluster at ")
    assert "run `ray get-auth-token` on the head node and put its output in ~/.ray/auth_token" in ours[0]
    assert "RAY_AUTH_TOKEN_PATH" in ours[0]
    assert result["bare_home"] == []  # a refused driver made no token of its own


def test_killed_campaign_resumes_with_every_run_exactly_once(serial, resumed_on_ray):
    spec, expected = serial
    out, recorded = resumed_on_ray.out, resumed_on_ray.recorded
    assert f"({recorded} already done, {len(spec.runs) - recorded} run now, 0 failed)" in resumed_on_ray.done.stdout
    ids = [json.loads(line)["row"]["run_id"] for line in (out / JOURNAL).read_text().splitlines()]
    assert collections.Counter(ids) == collections.Counter(r.run_id for r in spec.runs)  # each exactly once
    assert _rows(out) == expected


def test_a_failed_run_is_recorded_with_its_error_and_seed(small_spec, tmp_path):
    spec = load_spec(small_spec)
    broken = dataclasses.replace(spec.runs[1], run_id="broken", controller="no-such-controller")
    campaign = dataclasses.replace(spec, runs=(spec.runs[0], broken))
    report = run_campaign(campaign, tmp_path, use_ray=False, fmt="csv", plots=False, progress=None)
    assert (report.ran, report.failed) == (2, 1)
    row = read_journal(tmp_path)["broken"]["row"]
    assert row["status"] == "failed" and row["seed"] == broken.seed
    assert row["error"].startswith("KeyError: 'no-such-controller'")
    assert math.isnan(row["xte_rms_straight_m"])
    assert "`broken` (seed 1): KeyError" in (tmp_path / "summary.md").read_text()
    assert "broken" in (tmp_path / "results.csv").read_text()


def test_sitl_fidelity_flies_the_auto_follower_like_in_process(tmp_path):
    path = tmp_path / "sitl.toml"
    path.write_text(textwrap.dedent("""
        [campaign]
        seeds = [4]
        controllers = ["auto"]
        sitl_speedup = 20
        [[mission]]
        name = "short"
        lawnmower = { legs = 2, length_m = 30.0, spacing_m = 20.0 }
        [sea]
        current_speed_m_s = 0.2
    """))
    sitl = execute(load_spec(path, "sitl").runs[0])
    local = execute(load_spec(path).runs[0])
    assert sitl["status"] == "ok", sitl["error"]
    assert sitl["completed"] and local["completed"]
    assert abs(sitl["sim_time_s"] - local["sim_time_s"]) < 5.0  # measured: within 1 s
    for key in ("xte_rms_straight_m", "xte_max_straight_m", "xte_max_corner_m"):
        assert abs(sitl[key] - local[key]) < 0.15 * local[key] + 0.1, (key, sitl[key], local[key])


#: (text in SMALL, its replacement, what the error must say)
BAD_SPECS = [
    ('controllers = ["mpc-recommended", "mpc-paper", "los-pid", "auto"]', 'controllers = ["mpc-magic"]',
     "campaign.controllers names unknown 'mpc-magic'"),
    ("wind_speed_m_s = 5.0", "wave_height_m = -0.5", "sea.wave_height_m = -0.5 is out of range: allowed [0, 5] m"),
    ("current_speed_m_s = [0.0, 0.3]", "current_speed_m_s = []", "sea.current_speed_m_s = [] is an empty grid"),
    ("wind_speed_m_s = 5.0", "wave_hieght_m = 0.1",
     "unknown key 'sea.wave_hieght_m' (did you mean 'wave_height_m'?); allowed keys in sea: "),
    ("wind_from_deg = { uniform = [0.0, 360.0] }", "wind_from_deg = { uniform = [10, 5] }",
     "sea.wind_from_deg.uniform = [10, 5]: the upper bound is below the lower"),
    ("wind_speed_m_s = 5.0", "K_factor = [1.0, 0.0]", "sea.K_factor[1] = 0.0 is out of range: allowed [0.1, 10] -"),
    ("seeds = 3", "seeds = 0", "campaign.seeds = 0 must be a count in [1, 100000]"),
    ("seeds = 3", "seeds = [1, 1]", "campaign.seeds = [1, 1] repeats a seed"),
    ("seeds = 3", 'seeds = 3\nboats = ["catamaran"]', "campaign.boats names unknown 'catamaran'"),
    ("seeds = 3", "seeds = 3\nspeed = 3",
     "unknown key 'campaign.speed' (did you mean 'seeds'?); allowed keys in campaign: boats, "),
    ("[sea]", '[[mission]]\nfile = "nowhere.plan"\n\n[sea]', "mission[1].file = 'nowhere.plan': "),
    ("[sea]", "[[mission]]\nlawnmower = { legs = 0 }\n\n[sea]",
     "mission[1].lawnmower.legs = 0 is out of range: allowed [1, 100]"),
    ("wind_speed_m_s = 5.0", 'preset = "gps"', "sea.preset = 'gps' is not one of ideal, rtk, gnss, phone"),
    ("wind_speed_m_s = 5.0", 'preset = ["rtk", 2]', "sea.preset[1] = 2 is not one of ideal, rtk, gnss, phone"),
    ("wind_speed_m_s = 5.0", "preset = []", "sea.preset = [] is an empty grid"),
    ("wind_speed_m_s = 5.0", 'preset = { uniform = ["rtk", "phone"] }', "sea.preset = {'uniform': ['rtk', 'phone']}"),
    ("seeds = 3", "seeds = 3\nsitl_speedup = 500",
     "campaign.sitl_speedup = 500.0 is out of range: allowed [1.0, 200.0] x"),
    ("max_duration_s = 120", "max_duration_s = 0.5", "campaign.max_duration_s = 0.5 is out of range: allowed [1.0, "),
    ("seeds = 3\n", "", "campaign.seeds is missing"),
    ("legs = 2,", "legs = 2.5,", "mission[0].lawnmower.legs = 2.5 must be an integer in [1, 100]"),
    ("legs = 2,", "leg = 2,", "unknown key 'mission[0].lawnmower.leg' (did you mean 'legs'?); allowed keys in "
     "mission[0].lawnmower: heading_deg, legs, length_m, spacing_m"),
    ('name = "short"', 'name = "a/b"', "mission[0].name = 'a/b' must be a non-empty text without '/'"),
]  # fmt: skip


@pytest.mark.parametrize(("old", "new", "message"), BAD_SPECS)
def test_a_bad_spec_is_refused_naming_the_key(tmp_path, old, new, message):
    assert old in SMALL
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace(old, new, 1))
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)


def test_los_pid_is_refused_at_sitl_fidelity_and_the_cli_says_why(small_spec, tmp_path, capsys):
    from sim.__main__ import main  # through the alias ``python -m sim campaign``, which keeps its own name

    with pytest.raises(SpecError, match="names 'los-pid': cannot run at SITL fidelity: it exists only in-process"):
        load_spec(small_spec, "sitl")
    assert main(["campaign", str(small_spec), "--out", str(tmp_path), "--fidelity", "sitl"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usv-sim campaign: error: ") and "use --fidelity in-process for it" in err
    assert main(["campaign", str(small_spec)]) == 2
    assert "the following arguments are required: --out" in capsys.readouterr().err


def test_sitl_fidelity_flies_an_mpc_controller_with_the_companion_process(tmp_path):
    # at 10x, not 20x: at 20x one fresh-clone run in three scored no sample within the corner radius of the one
    # corner (its corner metrics were nan)
    path = tmp_path / "sitl.toml"
    path.write_text(textwrap.dedent("""
        [campaign]
        seeds = [4]
        controllers = ["mpc-recommended"]
        sitl_speedup = 10
        [[mission]]
        name = "short"
        lawnmower = { legs = 2, length_m = 30.0, spacing_m = 20.0 }
        [sea]
        current_speed_m_s = 0.2
    """))
    row = execute(load_spec(path, "sitl").runs[0])
    assert row["status"] == "ok", row["error"]
    assert row["completed"]  # the companion said "disengaged: mission complete"
    assert row["xte_max_corner_m"] < 10.0 and row["rudder_travel_deg_s"] > 0.0


def test_a_changed_spec_does_not_mix_into_an_old_output(small_spec, tmp_path, capsys):
    from experiments.campaign.cli import main

    one = tmp_path / "one.toml"
    one.write_text(SMALL.replace("seeds = 3", "seeds = [5]").replace('"mpc-paper", ', ""))
    assert main([str(one), "--out", str(tmp_path / "out"), "--serial", "--quiet", "--no-plots"]) == 0
    assert main([str(small_spec), "--out", str(tmp_path / "out"), "--serial", "--quiet"]) == 2
    assert "holds another campaign ('small', 6 runs, fidelity in-process)" in capsys.readouterr().err


def test_without_ray_the_command_says_how_to_install_it(small_spec, tmp_path):
    argv = ["campaign", str(small_spec), "--out", str(tmp_path), "--format", "csv"]
    code = f"import sys; sys.modules['ray'] = None; from experiments.__main__ import main; sys.exit(main({argv!r}))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=_env())
    assert done.returncode == 2
    assert "Ray is not installed: pip install 'usv-mpc[campaign]'" in done.stderr
    assert "--serial" in done.stderr


def test_the_token_source_is_named_in_ray_s_order(tmp_path):
    default = tmp_path / ".ray" / "auth_token"
    assert token_source({}, tmp_path) == (str(default), False)
    default.parent.mkdir()
    default.write_text("abc\n")
    assert token_source({}, tmp_path) == (str(default), True)
    empty = tmp_path / "empty"
    empty.write_text("\n")
    assert token_source({TOKEN_PATH_ENV: str(empty)}, tmp_path) == (f"{empty} (RAY_AUTH_TOKEN_PATH)", False)
    assert token_source({TOKEN_ENV: "t", TOKEN_PATH_ENV: str(empty)}, tmp_path) == ("the RAY_AUTH_TOKEN variable", True)
    assert "needs its authentication token, and" in refused_message("h:1", {TOKEN_PATH_ENV: str(empty)}, tmp_path)
    assert "refused this machine's token, from the RAY_AUTH_TOKEN variable" in refused_message("h:1", {TOKEN_ENV: "t"},
                                                                                               tmp_path)  # fmt: skip
    assert f"{MODE_ENV}=disabled sends no token" in refused_message("h:1", {MODE_ENV: "disabled"}, tmp_path)


def test_a_local_campaign_with_an_unreadable_token_file_says_so_in_one_line(small_spec, tmp_path):
    missing = tmp_path / "no-such-token"
    argv = _campaign_cli(str(small_spec), "--out", str(tmp_path / "out"), "--format", "csv")
    done = subprocess.run(argv, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
                          env={**_env(), TOKEN_PATH_ENV: str(missing)}, cwd=REPO)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    ours = [line for line in done.stderr.splitlines() if not RAY_NATIVE_LOG.match(line)]
    assert ours == [f"python -m experiments campaign: error: Ray could not read its authentication token from "
                    f"{missing} (RAY_AUTH_TOKEN_PATH): put a token in that file, or unset RAY_AUTH_TOKEN_PATH (a local "
                    f"campaign then makes ~/.ray/auth_token itself)"], done.stderr  # fmt: skip


def test_cross_track_metrics_on_a_known_trajectory():
    waypoints = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 40.0]])
    points = np.array([[10.0, 1.0], [25.0, -2.0], [60.0, 20.0], [49.0, 39.0], [55.0, -5.0]])
    dist, leg = polyline_distances(points, waypoints)
    np.testing.assert_allclose(dist, [1.0, 2.0, 10.0, 1.0, math.hypot(5.0, 5.0)])
    assert list(leg) == [0, 0, 1, 1, 0]
    t = np.arange(8) * 1.0
    track = np.array([[0.0, 0.0], [10.0, 0.2], [20.0, 3.0], [30.0, 0.1], [49.0, 4.0], [50.0, 15.0], [50.3, 25.0],
                      [50.1, 35.0]])  # fmt: skip
    m = score(t, track, np.radians([0.0, 10.0, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0]), waypoints, completed=True,
              corner_radius_m=5.0, settle_band_m=0.5)  # fmt: skip
    straight = np.array([0.0, 0.2, 3.0, 0.1, 0.0, 0.3, 0.1])  # every sample but the one at the corner
    assert m["xte_rms_straight_m"] == pytest.approx(math.sqrt(np.mean(straight**2)))
    assert m["xte_max_straight_m"] == 3.0 and m["xte_max_corner_m"] == pytest.approx(1.0)
    assert m["settling_mean_s"] == 0.0  # the leg after the corner stays within 0.5 m
    assert m["rudder_travel_deg_s"] == pytest.approx(60.0 / 7.0)


EXAMPLE_SPECS = [("sea_sweep", "in-process", 36), ("comparison", "in-process", 210), ("sitl", "sitl", 8)]


@pytest.mark.parametrize(("name", "fidelity", "runs"), EXAMPLE_SPECS)
def test_the_example_campaigns_are_valid(name, fidelity, runs):
    spec = load_spec(REPO / "examples" / "campaigns" / f"{name}.toml", fidelity)
    assert len(spec.runs) == runs
    assert len({r.run_id for r in spec.runs}) == runs


def _spec_with(tmp_path: Path, sea: str, controllers: str = '["mpc-recommended"]') -> CampaignSpec:
    path = tmp_path / "one.toml"
    path.write_text(textwrap.dedent(f"""
        [campaign]
        seeds = [3]
        boats = ["3dof"]
        controllers = {controllers}
        max_duration_s = 150
        [[mission]]
        name = "short"
        lawnmower = {{ legs = 2, length_m = 40.0, spacing_m = 20.0 }}
        [sea]
    """) + textwrap.dedent(sea))
    return load_spec(path)


def _context(run):
    from experiments.campaign.controllers import BoatContext
    from experiments.campaign.scenario import controller_model, mission_path, sim_config

    config = sim_config(run)
    return BoatContext(path=mission_path(run), mission_items=run.mission.items, frame=None, model=controller_model(
        run, config), cruise_throttle=0.5, rudder_limit_rad=config.vessel.rudder_limit_rad,
        sensors=config.sensors.preset)  # fmt: skip


def test_in_process_controllers_steer_on_the_estimate_with_the_runs_sensor_preset(tmp_path):
    from autopilot.follower import PathFollower
    from experiments.campaign.controllers import build_steering
    from experiments.campaign.scenario import sim_config
    from experiments.campaign.sitl import sim_arguments
    from usvcore.sensors import sensor_preset

    spec = _spec_with(tmp_path, 'preset = ["rtk", "phone"]\n', '["mpc-paper", "los-pid", "los-pid-raw"]')
    assert [r.sea_label for r in spec.runs] == ["preset=rtk"] * 3 + ["preset=phone"] * 3
    for run in spec.runs:
        preset = dict(run.sea)["preset"]
        assert sim_config(run).sensors.preset == preset  # the simulated sensors are the preset's
        assert ["--set", f'sensors.preset="{preset}"'] == sim_arguments(run)[2:4]  # and at SITL fidelity
        steering = build_steering(run.controller, _context(run))
        if run.controller == "mpc-paper":  # the companion's control step, with the preset's noise model
            follower = steering.follower
            assert isinstance(follower, PathFollower) and follower.sensors == sensor_preset(preset)
        elif run.controller == "los-pid":  # the baseline on the same estimator
            assert steering.pilot.estimator is not None
            assert steering.pilot.estimator.sensors == sensor_preset(preset)
        else:
            assert steering.pilot.estimator is None  # raw, as named
    rows = [execute(r) for r in spec.runs if r.controller == "mpc-paper"]
    assert all(r["status"] == "ok" and r["preset"] in ("rtk", "phone") for r in rows), rows


def test_noisy_ground_speed_does_not_rebuild_the_mpc_every_few_steps(tmp_path, monkeypatch):
    """GPS speed noise and waves move the measured speed past the MPC's 5 % tolerance many times a minute; the
    follower low-passes it and discretises only on its 5 % speed grid, each grid speed once (cached)."""
    import autopilot.mpc as mpc

    built: list[float] = []
    build = mpc.MpcProblem.build.__func__

    def counted(cls, model, config):
        built.append(model.U)
        return build(cls, model, config)

    monkeypatch.setattr(mpc.MpcProblem, "build", classmethod(counted))
    spec = _spec_with(tmp_path, """
        current_speed_m_s = 0.3
        wave_height_m = 0.5
        gust_std_m_s = 1.5
        wind_speed_m_s = 6.0
        gps_speed_noise_m_s = 0.15
    """)
    row = execute(spec.runs[0])
    assert row["status"] == "ok", row["error"]
    assert row["completed"]
    from autopilot.controller_config import RECOMMENDED

    steps = row["sim_time_s"] / RECOMMENDED.sample_time_s
    cruise = _context(spec.runs[0]).model.U
    assert len(built) == len(set(built)), built  # each discretisation once
    grid = [math.log(u / cruise) / math.log(1.05) for u in built]
    assert all(abs(k - round(k)) < 1e-6 for k in grid), built  # on the follower's 5 % grid
    assert len(built) <= 15 and len(built) < steps / 50, (len(built), steps)
