"""
Geodetic position over one piece of a trajectory, to rounding.

The displacement ``d = (lat, lon, h) - pos0`` from the piece's start solves

    lat' = v_N / (R_M + h),   lon' = v_E / ((R_N + h) cos lat),   h' = v_U

with the piece's closed-form (or Chebyshev) velocity ``v_n(tau)``.
The right-hand side depends on ``d`` only through the radii and ``cos lat``, i.e. with a
Lipschitz constant of order ``|v| / R``, so Picard iteration converges like
``(|v| T / R)^k / k!``.  The right-hand side is interpolated on cells at Chebyshev points
(:mod:`.chebyshev`) and integrated exactly: the cell integrals summed for the anchors,
and within a cell the interpolant's mean from the cell start.  Each iteration is one
vectorized pass over all nodes; it stops when the nodes no longer move above rounding.
"""

import math

import numpy as np

from . import chebyshev, earth

#: Chebyshev points per cell.
POINTS = 16
#: Largest bandwidth times cell half-length: the first neglected coefficient of a
#: sinusoid is then ``2 J_16(1) ~ 1.4e-18`` of its amplitude.
CELL_WR = 1.0
#: Longest cell [s].
MAX_CELL = 2.0
#: Most cells per piece (memory: 48 coefficients per cell).
MAX_CELLS = 1_000_000
#: Most Picard iterations (a run of hours converges in about ten).
MAX_ITER = 60
#: Cells solved together (bounds the working memory of a long piece).
CHUNK_CELLS = 8192

def _integral_weights(p):
    """``int_{-1}^{1} T_j ds``: ``2 / (1 - j^2)`` for even j, 0 for odd j."""
    j = np.arange(p)
    return np.where(j % 2 == 0, 2.0 / np.where(j == 1, 1.0, 1.0 - j * j), 0.0)


def geo_rate(lat0, h0, d, v):
    """Right-hand side of the position ODE, rows of ``d`` (N, 3) and ``v`` (N, 3) ENU."""
    lat, h = lat0 + d[:, 0], h0 + d[:, 2]
    s2 = np.sin(lat) ** 2
    w = 1.0 - earth.E2 * s2
    r_n = earth.A / np.sqrt(w)
    r_m = r_n * (1.0 - earth.E2) / w
    return np.stack([v[:, 1] / (r_m + h), v[:, 0] / ((r_n + h) * np.cos(lat)), v[:, 2]],
                    axis=-1)


class PiecePosition:
    """
    ``pos0 + d(tau)`` over a piece (see the module docstring).

    Parameters
    ----------
    piece : Piece
        With its velocity model set.
    pos0 : (3,) latitude [rad], longitude [rad], height [m] at the piece's start.
    """

    def __init__(self, piece, pos0):
        self.pos0 = np.asarray(pos0, dtype=float)
        T = float(piece.T)
        w = piece.bandwidth()
        half = 0.5 * MAX_CELL if w <= 0.0 else min(0.5 * MAX_CELL, CELL_WR / w)
        n_cells = min(MAX_CELLS, max(1, int(math.ceil(T / (2.0 * half)))))
        self.cell = T / n_cells
        self.coef = np.empty((n_cells, POINTS, 3))
        self.anchors = np.zeros((n_cells + 1, 3))
        self.iterations = 0
        # cells solved CHUNK_CELLS at a time, each run of cells from the end of the one
        # before: the working arrays stay bounded however long the piece is
        for first in range(0, n_cells, CHUNK_CELLS):
            last = min(n_cells, first + CHUNK_CELLS)
            self._solve(piece, first, last)

    def _solve(self, piece, first, last):
        """Picard iteration (module docstring) over cells ``first .. last - 1``."""
        lat0, h0 = float(self.pos0[0]), float(self.pos0[2])
        n = last - first
        rad = 0.5 * self.cell
        x = chebyshev.nodes(POINTS)
        tau = ((np.arange(first, last) + 0.5)[:, None] + 0.5 * x[None, :]) * self.cell
        v, _ = piece.velocity(tau.ravel())
        # node i of a cell sits rad (1 + x_i) after its start, where the displacement is
        # that times the interpolant's mean over [-1, x_i]: the same matrix for every cell
        q = chebyshev.mean_matrix(np.full(POINTS, -1.0), x, POINTS) * (rad * (1.0 + x))
        w_int = rad * _integral_weights(POINTS)
        start = self.anchors[first]
        d = np.broadcast_to(start, (n, POINTS, 3)).copy()
        for it in range(1, MAX_ITER + 1):
            g = geo_rate(lat0, h0, d.reshape(-1, 3), v).reshape(n, POINTS, 3)
            coef = chebyshev.fit(g, POINTS)
            anchors = np.vstack([start, start + np.cumsum(np.einsum("j,njw->nw", w_int, coef),
                                                          axis=0)])
            d_new = anchors[:-1, None, :] + np.einsum("ji,njw->niw", q, coef)
            moved = np.abs(d_new - d).max(axis=(0, 1))
            d = d_new
            if np.all(moved <= 2.0 * np.finfo(float).eps * np.abs(d).max(axis=(0, 1))):
                break
        self.iterations = max(self.iterations, it)
        self.coef[first:last] = coef
        self.anchors[first:last + 1] = anchors

    def sol(self, tau):
        """Position at ``tau`` (scalar -> (3,), (N,) -> (3, N)), like a dense ODE output."""
        scalar = np.ndim(tau) == 0
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        n_cells = len(self.coef)
        j = np.clip(np.floor(tau / self.cell).astype(int), 0, n_cells - 1)
        start = j * self.cell
        s = (tau - start) / (0.5 * self.cell) - 1.0
        d = self.anchors[j] + (tau - start)[:, None] * chebyshev.integrate_points(
            self.coef, j, np.full_like(s, -1.0), s)
        out = (d + self.pos0).T
        return out[:, 0] if scalar else out
