"""
The seed paper's experiments (``trajgen_ros.apps.paper``): the INS and inversion experiments
and the traditional inversion's divergence, with the numbers printed (``pytest -s``) and asserted.

All data are ideal; the INS starts from the truth.  Drifts are least-squares slopes over the
dynamic (last) segment, one second left out at each end (paper.FIT_MARGIN_S).
"""

import csv
import io
import math

import numpy as np
import pytest

from trajgen_ros.apps import cli, paper
from trajgen_ros.core import coning, earth
from trajgen_ros.core.validation import InputError

RATE = 100.0   # Hz, the rate the issue asks for (the paper gives none)


@pytest.fixture(scope="module")
def cache():
    """Generated data shared by the tests of this file (Tables 2/6, 3/7 share motions)."""
    return paper.Cache()


def _ins(cache, table, algorithms, second_order=(False,), rate=RATE):
    runs = paper.ins_experiment(tables=(table,), imu_rate_hz=rate, algorithms=algorithms,
                                second_order=second_order, cache=cache)
    return {(r.algorithm, r.second_order_rotation): r for r in runs}


def _cone(cache, table):
    seg = next(s for s in cache.scenario(table).segments if s.type in ("coning",
                                                                       "coning_precession"))
    return seg.alpha, seg.omega


def _gravity(sc):
    return float(earth.gravity_magnitude(np.array([sc.lat0]), np.array([sc.h0]),
                                         sc.gravity_model)[0])


# ----------------------------------------------------------------------------- (b) INS

@pytest.mark.parametrize("table", [6, 8])
def test_three_sample_attitude_beats_single_sample_in_coning_and_precession(cache, table):
    runs = _ins(cache, table, ("single_sample", "three_sample"))
    s, t = runs["single_sample", False], runs["three_sample", False]
    alpha, omega = _cone(cache, table)
    theory = coning.coning_drift_o2("single_sample", alpha, omega, 1.0 / RATE)
    print(f"\nTable {table}: max attitude error single_sample {s.attitude_max:.3e} rad, "
          f"three_sample {t.attitude_max:.3e} rad; single_sample drift "
          f"{s.attitude_drift_rad_s:.4e} rad/s vs O(alpha^2) theory {theory:.4e}")
    # single_sample's error is its coning drift -alpha^2 Omega lambda^2/12 (6.3e-10 rad/s,
    # O(alpha^2) form exact in lambda, O(alpha^4) ~ 3e-4 relative; the constant precession
    # rate of Table 8 changes it by O(c / (alpha Omega)) ~ 1e-3 at most): 1 %.
    assert s.attitude_drift_rad_s == pytest.approx(theory, rel=1e-2)
    # three_sample's own drift is ~1e-19 rad/s; what it shows (~1e-11 rad) is the rate steps
    # at segment starts and roundoff: at least 100x below single_sample's (measured ~2000x).
    assert t.attitude_max < 1e-2 * s.attitude_max


def test_three_sample_velocity_beats_single_sample_in_paddling(cache):
    runs = _ins(cache, 7, ("single_sample", "three_sample", "two_sample", "four_sample"),
                second_order=(False, True))
    s2, t2 = runs["single_sample", True], runs["three_sample", True]
    s1, t1 = runs["single_sample", False], runs["three_sample", False]
    gen = cache.generated(7, "exact", RATE)
    seg = next(x for x in gen.scenario.segments if x.type == "paddling")
    alpha, omega, dur = seg.alpha, seg.omega, seg.duration
    g = _gravity(gen.scenario)
    print(f"\nTable 7 max velocity error, second-order rotation: single_sample "
          f"{s2.velocity_max:.3e}, three_sample {t2.velocity_max:.3e} m/s; first-order: "
          f"single_sample {s1.velocity_max:.3e}, three_sample {t1.velocity_max:.3e} m/s")
    # With the complete (second-order) velocity rotation term three_sample is the better one
    # by orders of magnitude (measured ~400x): assert 10x.
    assert t2.velocity_max < 0.1 * s2.velocity_max
    # With the first-order term 1/2 dTheta x dV alone (the INS default) the multi-sample forms
    # carry the neglected 1/6 dTheta x (dTheta x dV): a 1 deg pitch oscillation under gravity
    # (dV ~ g T up) averages to alpha^2 Omega^2 T^2 g / 12 per second along Up, T = N h.
    # It grows as T^2; three_sample is then worse than single_sample.  The prediction neglects
    # terms O(lambda^2) and O(alpha^2) relative and the other errors (the second-order runs,
    # <= 5e-8 m/s): 2 % (measured <= 0.6 %).
    assert t1.velocity_max > s1.velocity_max
    for alg in ("two_sample", "three_sample", "four_sample"):
        r = runs[alg, False]
        n = {"two_sample": 2, "three_sample": 3, "four_sample": 4}[alg]
        pred = alpha ** 2 * omega ** 2 * (n / RATE) ** 2 * g / 12.0 * dur
        up = r.series.velocity_mps[-1, 2]
        print(f"  {alg}: final Up velocity error {up:.4e} m/s, predicted {pred:.4e} m/s "
              f"(with second-order term {runs[alg, True].velocity_final:.2e} m/s)")
        assert up == pytest.approx(pred, rel=2e-2)
        assert runs[alg, True].velocity_final < 0.02 * pred


def test_all_algorithms_agree_in_turning(cache):
    runs = _ins(cache, 5, paper.INS_ALGORITHMS, second_order=(False, True))
    dis = paper.attitude_disagreement(list(runs.values()))
    worst = max(r.attitude_max for r in runs.values())
    print(f"\nTable 5: {len(runs)} runs; largest pairwise attitude difference {dis:.3e} rad, "
          f"largest attitude error {worst:.3e} rad")
    for (alg, so), r in sorted(runs.items()):
        print(f"  {alg:<18} 2nd-order={so!s:<5} att {r.attitude_max:.3e} rad, vel "
              f"{r.velocity_max:.3e} m/s, pos {r.position_final:.3e} m")
    # The paper's low-dynamic finding: every algorithm is as good as any other to 1e-6 rad.
    assert dis <= 1e-6
    assert worst <= 1e-6


# ----------------------------------------------------------------------------- (c) flattery

@pytest.mark.parametrize("rate", [25.0, 10.0])
def test_one_plus_previous_inversion_flatters_one_plus_previous(cache, rate):
    rows = {(r.data, r.algorithm): r
            for r in paper.flattery_experiment(rates_hz=(rate,), cache=cache)}
    alpha, omega = _cone(cache, paper.FLATTERY_TABLE)
    h = 1.0 / rate
    o2_opp = coning.coning_drift_o2("one_plus_previous", alpha, omega, h)
    o2_three = coning.coning_drift_o2("three_sample", alpha, omega, h)
    asym = alpha ** 2 * omega * (omega * h) ** 4 / 60.0       # +alpha^2 Omega lambda^4 / 60
    eo, et = rows["exact", "one_plus_previous"], rows["exact", "three_sample"]
    oo = rows["one_plus_previous", "one_plus_previous"]
    ot = rows["one_plus_previous", "three_sample"]
    print(f"\nTable {paper.FLATTERY_TABLE} coning at {rate:g} Hz (lambda = {omega * h:.4f}), "
          f"coning drift [rad/s]:")
    print(f"  exact data:             one_plus_previous {eo.drift_rad_s:+.4e} (theory "
          f"{o2_opp:+.4e}), three_sample {et.drift_rad_s:+.4e} (theory {o2_three:+.4e})")
    print(f"  one_plus_previous data: one_plus_previous {oo.drift_rad_s:+.4e} (theory 0), "
          f"three_sample {ot.drift_rad_s:+.4e} (theory {o2_three - o2_opp:+.4e}, "
          f"+a^2 W l^4/60 = {asym:+.4e})")
    signal = abs(o2_opp)
    # Measurement floor: three_sample's own drift is ~1e-3 of the signal, so what it shows on
    # exact data is the floor (Earth-rate coupling of the mechanization: 0.04 signal at
    # 25 Hz, 0.01 at 10 Hz; without Earth rate it is gone).  Tolerance: twice the floor plus
    # 1 % (O(alpha^2) relative and the O(lambda^2) difference of theory forms).
    floor = abs(et.drift_rad_s - o2_three)
    tol = 2.0 * floor + 0.01 * signal
    assert floor < 0.1 * signal
    # Beside it, the exact-increment result: each algorithm shows its own theoretical drift.
    assert abs(eo.drift_rad_s - o2_opp) <= tol
    # On data made by its own inversion one_plus_previous reproduces the truth: no drift
    # (roundoff only; measured <= 0.2 % of the signal).
    assert abs(oo.drift_rad_s) <= 0.01 * signal
    # ... and three_sample inherits -drift(one_plus_previous): ~ +alpha^2 Omega lambda^4 / 60.
    assert abs(ot.drift_rad_s - (o2_three - o2_opp)) <= tol
    assert ot.drift_rad_s == pytest.approx(asym, abs=tol + abs(asym - (o2_three - o2_opp)))
    # The ranking flips: on one_plus_previous data the paper's algorithm looks the better one.
    assert abs(et.drift_rad_s) < abs(eo.drift_rad_s)
    assert abs(oo.drift_rad_s) < abs(ot.drift_rad_s)


# ----------------------------------------------------------------------------- (a) inversions

def test_traditional_inversion_diverges_in_velocity_under_coning(cache):
    alpha, omega = _cone(cache, 2)
    runs = paper.inversion_experiment(tables=(2,), imu_rate_hz=RATE,
                                      inversions=("traditional", "exact"),
                                      algorithms=("one_plus_previous",), cache=cache)
    slow = paper.inversion_experiment(tables=(2,), imu_rate_hz=RATE / 2,
                                      inversions=("traditional",),
                                      algorithms=("one_plus_previous",), cache=cache)[0]
    tr, ex = (next(r for r in runs if r.inversion == k) for k in ("traditional", "exact"))
    g = _gravity(cache.scenario(2))
    _, t0, t1 = tr.segment
    # Rates sampled at interval ends times h integrate to the angle plus h/2 (omega(t) -
    # omega(t0+)): after the pitch-rate step alpha Omega at the cone's start (eq. 9) a constant
    # tilt h alpha Omega / 2 misprojects gravity, so the velocity error grows by
    # g h alpha Omega / 2 (first order in h; the tilt is exact to O(h^2), 1 % covers it).
    pred = g * alpha * omega / (2.0 * RATE)
    print(f"\nTable 2 coning segment ({t1 - t0:g} s): velocity-error growth traditional "
          f"{tr.velocity_drift_mps2:.4e} m/s^2 (g h a W / 2 = {pred:.4e}), at {RATE / 2:g} Hz "
          f"{slow.velocity_drift_mps2:.4e}; exact {ex.velocity_drift_mps2:.3e} m/s^2. Final "
          f"velocity error traditional {tr.velocity_final:.4e} m/s, exact {ex.velocity_final:.3e}")
    assert tr.velocity_drift_mps2 == pytest.approx(pred, rel=1e-2)
    assert slow.velocity_drift_mps2 == pytest.approx(2.0 * pred, rel=2e-2)   # O(h): halves with h
    # It diverges: the final error is the growth over the segment (0.054 m/s).
    assert tr.velocity_final > 0.9 * pred * (t1 - t0)
    # Exact increments: the growth is the INS's own (~2e-8 m/s^2, rotation-term residual and
    # coning drift), at least 1000x smaller, and the final error stays below 1e-5 m/s.
    assert ex.velocity_drift_mps2 < 1e-3 * tr.velocity_drift_mps2
    assert ex.velocity_final < 1e-5


# ----------------------------------------------------------------------------- run()

def test_run_writes_tables_figures_and_readme(tmp_path):
    out = tmp_path / "paper"
    log = io.StringIO()
    calls = []
    rc = paper.run(out, imu_rate_hz=50.0, tables=(1, 5), flattery_rates_hz=(10.0,), workers=2,
                   stream=log, progress=lambda n, total=None: calls.append((n, total)))
    assert rc == 0
    # the progress: 0 of the two jobs (tables 1/5; the flattery table with table 2's data),
    # then one step as each is done
    assert calls == [(0, 2), (1, 2), (1, 2)]
    for name in ("README.md", "inversion.csv", "ins.csv", "flattery.csv", "table1_inversion.png",
                 "table5_ins.png", "flattery.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for name in ("table2_inversion.png", "table6_ins.png"):
        assert not (out / name).exists()
    with open(out / "ins.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(paper.INS_ALGORITHMS)
    for row in rows:
        for key in ("attitude_max_rad", "velocity_max_mps", "position_final_m"):
            assert math.isfinite(float(row[key]))
        assert float(row["attitude_max_rad"]) < 1e-6
    with open(out / "inversion.csv") as f:
        inv = list(csv.DictReader(f))
    assert {r["inversion"] for r in inv} == set(paper.INVERSIONS)
    text = (out / "README.md").read_text()
    log = log.getvalue()
    print(log)
    assert "## Findings" in text and "agree to <= 1e-6 rad" in text
    assert "| 5 | turning | three_sample |" in text
    assert "(c) flattery" in log and f"wrote      {out / 'README.md'}" in log
    # a second run into the same folder replaces the files
    calls.clear()
    assert paper.run(out, imu_rate_hz=50.0, tables=(5,), flattery_rates_hz=(), plots=False,
                     workers=1, stream=io.StringIO(),
                     progress=lambda n, total=None: calls.append((n, total))) == 0
    assert "| 1 |" not in (out / "README.md").read_text()
    assert calls == [(0, 1), (1, 1)]


def test_cli_paper_shows_the_progress_bar_on_a_terminal(tmp_path, monkeypatch):
    """``trajgen paper`` counts its jobs on the offline commands' bar (here one small job)."""
    from test_write_stream import _Terminal
    from trajgen_ros.apps import progress as prog
    real = paper.run

    def small(output, *, imu_rate_hz, progress):
        return real(output, imu_rate_hz=imu_rate_hz, tables=(5,), flattery_rates_hz=(),
                    plots=False, workers=1, stream=io.StringIO(), progress=progress)
    monkeypatch.setattr(paper, "run", small)
    term = _Terminal()
    monkeypatch.setattr(prog.sys, "stderr", term)
    monkeypatch.setattr(prog, "PROGRESS_DELAY_S", 0.0)
    assert cli.main(["paper", "-o", str(tmp_path / "p"), "--imu-rate", "50"]) == 0
    assert "paper:" in term.text and "job" in term.text, term.text
    # not a terminal: nothing on stderr
    monkeypatch.setattr(prog.sys, "stderr", io.StringIO())
    assert cli.main(["paper", "-o", str(tmp_path / "q"), "--imu-rate", "50"]) == 0
    assert prog.sys.stderr.getvalue() == ""


def test_run_bad_input(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    cases = [
        (dict(output_dir=afile), "output", "exists and is not a folder"),
        (dict(output_dir=afile / "sub"), "output", "cannot write there"),
        (dict(output_dir="/proc/trajgen_paper_test"), "output", "cannot write there"),
        (dict(output_dir=tmp_path / "o", imu_rate_hz=5000), "imu_rate_hz", "must be in"),
        (dict(output_dir=tmp_path / "o", imu_rate_hz="fast"), "imu_rate_hz", "must be a number"),
        (dict(output_dir=tmp_path / "o", tables=(9,)), "tables", "paper table numbers"),
        (dict(output_dir=tmp_path / "o", workers=0), "workers", ">= 1"),
    ]
    for kw, field, text in cases:
        with pytest.raises(InputError) as exc:
            paper.run(**kw, stream=io.StringIO())
        assert exc.value.field == field and text in str(exc.value), (kw, str(exc.value))
    assert not (tmp_path / "o").exists()      # checked before any work or folder is made


def test_cli_paper_bad_output(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert cli.main(["paper", "-o", str(afile)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"trajgen: error: --output: exists and is not a folder, got '{afile}'"]
