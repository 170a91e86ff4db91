"""The position solution of a long piece, solved a run of cells at a time, is the solution."""

import numpy as np

from conftest import traj_of
from trajgen_ros.core import position


def test_chunked_position_equals_the_whole_piece_solution(monkeypatch):
    segs = [{"type": "accelerate", "duration_s": 5, "accel_mps2": 2.0},
            {"type": "coning", "duration_s": 60, "cone_angle_deg": 2.0, "frequency_hz": 1.0}]
    whole = traj_of(segs)
    n_cells = whole.position_of(1).n_cells
    assert n_cells > 100
    monkeypatch.setattr(position, "CHUNK_CELLS", 37)      # many runs, one cut mid-cycle
    chunked = traj_of(segs)
    t = np.linspace(0.0, whole.duration, 20001)
    a, b = whole.evaluate(t), chunked.evaluate(t)
    # the same ODE solved to rounding either way: differences at the rounding of the
    # displacement (|d| ~ 1e-4 rad, 1e2 m over the piece)
    assert np.max(np.abs(a.lat - b.lat)) < 1e-15
    assert np.max(np.abs(a.lon - b.lon)) < 1e-15
    assert np.max(np.abs(a.h - b.h)) < 1e-10
    # continuous across every run boundary: the end of one run is the start of the next
    sol = chunked.position_of(1)
    for k in range(37, n_cells, 37):
        tau = k * sol.cell
        left = sol.sol(np.array([tau - 1e-12]))[:, 0]
        right = sol.sol(np.array([tau + 1e-12]))[:, 0]
        assert np.allclose(left, right, rtol=0, atol=1e-9)
