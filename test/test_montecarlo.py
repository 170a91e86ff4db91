"""
``trajgen montecarlo``: statistics against theory, executors, interruption and resume, bad input.

The campaign: a static IMU for 60 s at 100 Hz with angle random walk only (N_g = 0.5 deg/sqrt(h)),
200 runs.  Tolerances:

- sigma of the attitude error at the end against ARW sqrt(t): the sample sigma of n Gaussian
  values has relative spread 1/sqrt(2 (n - 1)) (chi-square with n - 1 degrees of freedom): 5.0 %
  for one axis with n = 200, 2.9 % for the three ENU axes pooled (independent and of equal
  variance for isotropic ARW).  The pooled sigma must agree within 10 % (3.5 spreads), each axis
  within 15 % (3 spreads).
- The horizontal velocity sigma against g N_g sqrt(t^3 / 3) (the tilt tipping gravity) and the
  position sigma against g N_g sqrt(t^5 / 20): the same spread pooled over East and North
  (3.5 %), within 12 % (3.4 spreads); the Schuler coupling changes them by about
  (omega_s t)^2 / 10 ~ 0.1 % at 60 s.
- The predicted sigma (linear error model) against the closed forms: 0.5 % (Earth-rate and Schuler
  couplings over 60 s are below 0.1 %; the propagation is exact per step).
- Executors, resume: identical files, byte for byte.
"""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from trajgen_ros.apps import cli, montecarlo
from trajgen_ros.apps.montecarlo import theory
from trajgen_ros.apps.montecarlo.runs import run_rng

RUNS = 200
ARW_DEG_RTH = 0.5
ARW = ARW_DEG_RTH * math.pi / 180.0 / 60.0          # [rad/sqrt(s)]
DURATION_S = 60.0
SCENARIO = f"""
name: static_arw
description: "A static IMU for {DURATION_S:g} s with angle random walk only"
origin: {{lat_deg: 45.0, lon_deg: 10.0, h_m: 100.0}}
initial: {{yaw_deg: 30.0, pitch_deg: 0.0, roll_deg: 0.0, speed_mps: 0.0}}
imu_rate_hz: 100
truth_rate_hz: 100
gravity_model: wgs84
earth_rate: true
body_axes: flu
imu_errors: {{gyro: {{arw_deg_rth: {ARW_DEG_RTH}}}}}
segments:
  - {{type: hold, duration_s: {DURATION_S:g}}}
"""
COMPARED = ("runs.csv", "summary.csv")


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("mc_scenario") / "static_arw.yaml"
    path.write_text(SCENARIO, encoding="utf-8")
    return path


def _campaign(scenario, out, **kw):
    import io
    buf = io.StringIO()
    status = montecarlo.run(str(scenario), runs=kw.pop("runs", RUNS), algorithm="three_sample",
                            output=out, seed=7, out=buf, err_out=io.StringIO(), **kw)
    return status, buf.getvalue()


@pytest.fixture(scope="module")
def local_run(scenario_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("mc_local") / "campaign"
    status, text = _campaign(scenario_file, out, workers=2)
    return {"status": status, "out": out, "stdout": text}


def _summary(out):
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def _rows(out):
    with open(out / "runs.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_run_seed_is_the_spawned_child_whatever_n():
    for n in (5, 50):
        children = np.random.SeedSequence(7).spawn(n)
        for i in (0, 3, 4):
            ours = run_rng(7, i).standard_normal(4)
            ref = np.random.default_rng(children[i]).standard_normal(4)
            assert np.array_equal(ours, ref)
    assert not np.array_equal(run_rng(7, 0).standard_normal(4), run_rng(7, 1).standard_normal(4))


def test_campaign_writes_rows_summary_figures_manifest(local_run):
    assert local_run["status"] == 0, local_run["stdout"]
    out = local_run["out"]
    rows = _rows(out)
    assert [int(r["run"]) for r in rows] == list(range(RUNS))
    assert all(r["status"] == "done" for r in rows)
    for stat in ("max", "rms", "final"):
        assert f"heading_rad_{stat}" in rows[0] and f"pos_up_m_{stat}" in rows[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["done"] == RUNS
    assert manifest["campaign"]["algorithm"] == "three_sample"
    assert manifest["campaign"]["seed"] == 7
    assert set(manifest["status"].values()) == {"done"}
    for name in ("attitude", "velocity", "position"):
        png = out / f"envelope_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = _summary(out)
    assert len(summary) == montecarlo.DEFAULT_POINTS
    assert float(summary[-1]["t_s"]) == pytest.approx(DURATION_S, abs=1e-9)
    assert int(summary[-1]["runs"]) == RUNS
    # the final values in the rows are the summary's last point
    finals = np.array([float(r["heading_rad_final"]) for r in rows])
    assert float(summary[-1]["heading_rad_std"]) == pytest.approx(np.std(finals, ddof=1),
                                                                   rel=1e-9)


def test_attitude_sigma_at_the_end_is_arw_sqrt_t(local_run):
    last = _summary(local_run["out"])[-1]
    t = float(last["t_s"])
    expected = ARW * math.sqrt(t)
    axes = ("tilt_east_rad", "tilt_north_rad", "heading_rad")
    sig = np.array([float(last[f"{a}_std"]) for a in axes])
    pooled = math.sqrt(np.mean(sig ** 2))
    assert pooled == pytest.approx(expected, rel=0.10), (sig, expected)
    for a, s in zip(axes, sig):
        assert s == pytest.approx(expected, rel=0.15), (a, s, expected)
    euler = np.array([float(last[f"{a}_std"]) for a in ("roll_rad", "pitch_rad", "yaw_rad")])
    assert math.sqrt(np.mean(euler ** 2)) == pytest.approx(expected, rel=0.10), euler
    # the drawn prediction is the closed form
    for a in axes + ("roll_rad", "pitch_rad", "yaw_rad"):
        assert float(last[f"{a}_pred_std"]) == pytest.approx(expected, rel=0.005), a


def test_horizontal_velocity_sigma_is_the_tilt_through_gravity(local_run):
    last = _summary(local_run["out"])[-1]
    t = float(last["t_s"])
    g = 9.806                                   # at 45 deg latitude, 100 m: 9.8059
    expected = g * ARW * math.sqrt(t ** 3 / 3.0)
    sig = np.array([float(last[f"vel_{a}_mps_std"]) for a in ("east", "north")])
    assert math.sqrt(np.mean(sig ** 2)) == pytest.approx(expected, rel=0.12), (sig, expected)
    for a in ("east", "north"):
        assert float(last[f"vel_{a}_mps_pred_std"]) == pytest.approx(expected, rel=0.005)
    # position: the double integral of the tilt, g N_g sqrt(t^5 / 20)
    expected_p = g * ARW * math.sqrt(t ** 5 / 20.0)
    sig_p = np.array([float(last[f"pos_{a}_m_std"]) for a in ("east", "north")])
    assert math.sqrt(np.mean(sig_p ** 2)) == pytest.approx(expected_p, rel=0.12), sig_p
    for a in ("east", "north"):
        assert float(last[f"pos_{a}_m_pred_std"]) == pytest.approx(expected_p, rel=0.005)
    # vertical: only the Coriolis term 2 Omega cos(lat) dv_E, 400 times smaller; the linear
    # model predicts it, one axis: 15 % (3 spreads)
    up, up_pred = float(last["vel_up_mps_std"]), float(last["vel_up_mps_pred_std"])
    assert up_pred < 5e-3 * expected
    assert up == pytest.approx(up_pred, rel=0.15)


def test_prediction_matches_the_closed_forms_with_biases_and_vrw():
    from trajgen_ros.core.errors import parse_error_model
    from trajgen_ros.core.generate import generate
    from trajgen_ros.core.scenario import parse_scenario
    import yaml

    data = yaml.safe_load(SCENARIO)
    data["initial"]["yaw_deg"] = 0.0       # body axes FLU = N, W, U: map them below
    sc = parse_scenario(data, name="static")
    model = parse_error_model({"gyro": {"arw_deg_rth": 0.3, "turn_on_bias_deg_h": 20.0},
                               "accel": {"vrw_ug_rthz": 200.0, "turn_on_bias_ug": 300.0}})
    gen = generate(sc, ideal=True)
    t = np.linspace(0.0, DURATION_S, 31)
    pred = theory.predict(model, gen.truth, gen.ideal_imu, earth_rate=True,
                          gravity_model="wgs84", t_out=t)
    g = 9.80594
    closed = theory.closed_form_static(model, t, g)
    # isotropic terms: the body axes' orientation does not matter
    for j, name in enumerate(("tilt_east_rad", "tilt_north_rad", "heading_rad")):
        np.testing.assert_allclose(pred.std[name][1:], closed["attitude_std"][1:, j], rtol=5e-3)
    for j, name in enumerate(("vel_east_mps", "vel_north_mps", "vel_up_mps")):
        np.testing.assert_allclose(pred.std[name][1:], closed["velocity_std"][1:, j], rtol=5e-3)
    # fixed accelerometer bias: the velocity grows as b_a t, the position as b_a t^2 / 2
    biased = parse_error_model({"accel": {"bias_ug": [500.0, 0.0, 0.0]}})
    pred_b = theory.predict(biased, gen.truth, gen.ideal_imu, earth_rate=True,
                            gravity_model="wgs84", t_out=t)
    b_a = 500e-6 * 9.80665             # body x = forward = North at yaw 0
    np.testing.assert_allclose(pred_b.mean["vel_north_mps"][1:], b_a * t[1:], rtol=5e-3)
    np.testing.assert_allclose(pred_b.mean["pos_north_m"][1:], b_a * t[1:] ** 2 / 2, rtol=5e-3)


def test_fixed_biases_predicted_mean_is_what_the_ins_does():
    """
    Fixed gyro and accelerometer biases, no noise: one run is the mean.  The tilt grows as
    phi = C b t, the horizontal velocity as g phi t / 2 + (C b_a) t, the position one
    integral further.  The INS must follow the linear model to 1 % of each component's largest
    value (the model neglects second-order tilt terms, ~ phi ~ 2e-3); the closed forms, which
    also neglect the Earth-rate rotation of phi (Omega t / 2 ~ 2e-3) and the Coriolis term
    2 Omega sin(lat) t / 3 ~ 2e-3 of the other horizontal velocity (larger by 10 here: 2 %),
    must agree with the model to 3 %.
    """
    from trajgen_ros.core.errors import parse_error_model
    from trajgen_ros.core.generate import generate
    from trajgen_ros.core.scenario import parse_scenario
    from trajgen_ros.apps.montecarlo.runs import NAMES, Campaign, run_one
    import yaml

    data = yaml.safe_load(SCENARIO)
    data["initial"]["yaw_deg"] = 0.0       # FLU body x = North, y = West, z = Up
    sc = parse_scenario(data, name="static")
    gen = generate(sc, ideal=True)
    b_g = np.array([5.0, -3.0, 8.0]) * math.pi / 180.0 / 3600.0
    b_a = np.array([200.0, -100.0, 50.0]) * 1e-6 * 9.80665
    model = parse_error_model({"gyro": {"bias_rad_s": b_g.tolist()},
                               "accel": {"bias_m_s2": b_a.tolist()}})
    run = run_one(Campaign(truth=gen.truth, ideal_imu=gen.ideal_imu, model=model,
                           algorithm="three_sample", gravity_model="wgs84", earth_rate=True,
                           seed=0, points=31), 0)
    t = run.t_grid
    pred = theory.predict(model, gen.truth, gen.ideal_imu, earth_rate=True,
                          gravity_model="wgs84", t_out=t)
    enu = lambda b: np.array([-b[1], b[0], b[2]])          # noqa: E731 - body -> ENU at yaw 0
    phi, acc, g = enu(b_g)[None] * t[:, None], enu(b_a), 9.80594
    closed = {"tilt_east_rad": phi[:, 0], "tilt_north_rad": phi[:, 1], "heading_rad": phi[:, 2],
              "vel_east_mps": g * phi[:, 1] * t / 2 + acc[0] * t,
              "vel_north_mps": -g * phi[:, 0] * t / 2 + acc[1] * t,
              "pos_east_m": g * phi[:, 1] * t ** 2 / 6 + acc[0] * t ** 2 / 2,
              "pos_north_m": -g * phi[:, 0] * t ** 2 / 6 + acc[1] * t ** 2 / 2}
    for name, expected in closed.items():
        measured = run.series[:, NAMES.index(name)]
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(pred.mean[name], expected, rtol=0, atol=0.03 * scale,
                                   err_msg=name)
        np.testing.assert_allclose(measured, pred.mean[name], rtol=0, atol=0.01 * scale,
                                   err_msg=name)


def test_dask_local_cluster_gives_the_same_numbers(local_run, scenario_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        status, text = _campaign(scenario_file, out, scheduler=cluster.scheduler_address)
    assert status == 0, text
    assert "Dask scheduler" in text
    for name in COMPARED:
        assert (out / name).read_bytes() == (local_run["out"] / name).read_bytes(), name


def _done(out):
    try:
        return json.loads((out / "manifest.json").read_text())["done"]
    except (OSError, ValueError, KeyError):
        return 0


def test_sigint_keeps_finished_runs_and_resume_completes_them(local_run, scenario_file, tmp_path):
    out = tmp_path / "stopped"
    cmd = [sys.executable, "-m", "trajgen_ros.apps.cli", "montecarlo", str(scenario_file),
           "--runs", str(RUNS), "--algorithm", "three_sample", "--seed", "7", "--workers", "1",
           "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60.0
    while _done(out) < 5 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    last = stderr.strip().splitlines()[-1]
    manifest = json.loads((out / "manifest.json").read_text())
    kept = manifest["done"]
    assert 5 <= kept < RUNS, last
    assert last.startswith(f"trajgen: interrupted: {kept} of {RUNS} runs kept in {out}; "
                           "resume with: trajgen montecarlo "), last
    assert "--resume -o" in last
    assert len(_rows(out)) == kept
    assert manifest["complete"] is False
    status, text = _campaign(scenario_file, out, workers=2, resume=True)
    assert status == 0, text
    assert f"{kept} already finished" in text
    for name in COMPARED:
        assert (out / name).read_bytes() == (local_run["out"] / name).read_bytes(), name


# ----------------------------------------------------------------------------- bad input

def _cli_error(capsys, argv):
    status = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2, err
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("n", ["0", "-3"])
def test_runs_must_be_positive(capsys, scenario_file, tmp_path, n):
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", n, "--algorithm",
                               "three_sample", "-o", str(tmp_path / "x")])
    assert line == f"trajgen: error: --runs: must be an integer > 0, got {n}"
    assert not (tmp_path / "x").exists()


def test_non_empty_folder_without_resume(capsys, scenario_file, tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", "3", "--algorithm",
                               "three_sample", "-o", str(tmp_path / "x")])
    assert line.startswith("trajgen: error: --output: exists and is not empty (--resume")
    assert os.listdir(tmp_path / "x") == ["keep.txt"]


def test_resume_of_another_campaign_or_of_nothing(capsys, local_run, scenario_file, tmp_path):
    before = (local_run["out"] / "runs.csv").read_bytes()
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", str(RUNS),
                               "--algorithm", "three_sample", "--seed", "8", "--resume",
                               "-o", str(local_run["out"])])
    assert "--resume: holds a different campaign (seed 7 there, 8 here)" in line
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", str(RUNS),
                               "--algorithm", "two_sample", "--seed", "7",
                               "--resume", "-o", str(local_run["out"])])
    assert "different campaign (algorithm 'three_sample' there" in line
    assert (local_run["out"] / "runs.csv").read_bytes() == before
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", "3", "--algorithm",
                               "three_sample", "--resume", "-o", str(tmp_path / "none")])
    assert line.startswith("trajgen: error: --resume: no campaign to resume")


def test_unreachable_scheduler_fails_within_10_s(capsys, scenario_file, tmp_path):
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", "3", "--algorithm",
                               "three_sample", "--scheduler", "tcp://127.0.0.1:9",
                               "-o", str(tmp_path / "x")])
    assert time.monotonic() - t0 < 10.0
    assert line.startswith("trajgen: error: --scheduler: cannot reach the Dask scheduler")
    assert line.endswith("got 'tcp://127.0.0.1:9'")


def test_resume_dir_of_a_complete_campaign_recomputes_nothing(capsys, local_run, scenario_file):
    before = {n: (local_run["out"] / n).read_bytes() for n in COMPARED}
    status = cli.main(["montecarlo", str(scenario_file), "--runs", str(RUNS), "--algorithm",
                       "three_sample", "--seed", "7", "--workers", "1",
                       "--resume", str(local_run["out"])])
    text = capsys.readouterr().out
    assert status == 0, text
    assert f"{RUNS} already finished" in text
    for name in COMPARED:
        assert (local_run["out"] / name).read_bytes() == before[name], name


def test_output_is_required_without_resume_dir(capsys, scenario_file):
    line = _cli_error(capsys, ["montecarlo", str(scenario_file), "--runs", "3", "--algorithm",
                               "three_sample"])
    assert line == "trajgen: error: --output: is required (or --resume DIR)"
