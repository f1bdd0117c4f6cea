"""A chi-square test of a sampler of directions on the sphere against its density (the 2-D companion of samplerstats.py).

The sphere is cut into THETA_BINS x PHI_BINS cells, even in cos(theta) and phi
about a frame's z axis (equal solid angles). Each cell's expected count is the
density integrated over it by a midpoint rule (CELL_THETA_POINTS even in theta by CELL_POINTS in
phi), refined (LEVELS) in the cells where a finer rule still changes it; cells
expected to hold fewer than MIN_EXPECTED samples are pooled, as pbrt's and
Mitsuba's chi-square tests pool them, and the pooled remainder is one more cell.
"""

import numpy as np
from scipy import stats

THETA_BINS = 16
PHI_BINS = 32
CELL_POINTS = 8
CELL_THETA_POINTS = 32
MIN_EXPECTED = 5.0


def cell_nodes(cells, theta_points, phi_points):
    """Midpoint-rule nodes (len(cells), theta_points * phi_points, 3) of cells (i, j) and their solid angles.

    The nodes are even in theta within a cell (its edges even in cos theta), weighted by sin theta:
    near the poles an even cos theta grid would step over a sharp lobe.
    """
    cells = np.asarray(cells).reshape(-1, 2)
    i, j = cells[:, 0].astype(float), cells[:, 1].astype(float)
    lo = np.arccos(np.clip(-1.0 + 2.0 * (i + 1) / THETA_BINS, -1.0, 1.0))
    hi = np.arccos(np.clip(-1.0 + 2.0 * i / THETA_BINS, -1.0, 1.0))
    a = (np.arange(theta_points) + 0.5) / theta_points
    b = (np.arange(phi_points) + 0.5) / phi_points
    theta = lo[:, None] + a[None, :] * (hi - lo)[:, None]  # (C, T)
    phi = (j[:, None] + b[None, :]) * (2.0 * np.pi / PHI_BINS)  # (C, P)
    tt, pp = theta[:, :, None], phi[:, None, :]
    d = np.stack(np.broadcast_arrays(np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)), axis=-1).reshape(len(cells), -1, 3)
    w = (np.sin(theta) * ((hi - lo) / theta_points)[:, None])[:, :, None] * (2.0 * np.pi / (PHI_BINS * phi_points))
    return d, np.broadcast_to(w, (len(cells), theta_points, phi_points)).reshape(len(cells), -1)


# the refinement levels of the cells' quadrature: (theta nodes, phi nodes) per cell
LEVELS = ((CELL_THETA_POINTS, CELL_POINTS), (128, 32), (512, 128), (1024, 512))
# a cell's integral has converged when two levels agree to this (relative), or to 0.5 expected samples
LEVEL_RTOL = 1e-3


def cell_integrals(pdf, n_total, levels=LEVELS):
    """The density's integral over every cell, refined level by level in the cells where it still changes."""
    cells = np.array([(i, j) for i in range(THETA_BINS) for j in range(PHI_BINS)])

    def integrate(chosen, level):
        out = np.zeros(len(chosen))
        per = max(1, 2_000_000 // (level[0] * level[1]))
        for k in range(0, len(chosen), per):
            d, w = cell_nodes(chosen[k : k + per], *level)
            out[k : k + per] = (pdf(d.reshape(-1, 3)).reshape(w.shape) * w).sum(axis=1)
        return out

    value = integrate(cells, levels[0])
    todo = np.arange(len(cells))
    for level in levels[1:]:
        finer = integrate(cells[todo], level)
        change = np.abs(finer - value[todo])
        value[todo] = finer
        todo = todo[(change > LEVEL_RTOL * np.abs(finer)) & (change * n_total > 0.5)]
        if not len(todo):
            break
    return value.reshape(THETA_BINS, PHI_BINS)


def cell_of(directions):
    """The cell (theta index, phi index) of unit directions (N, 3)."""
    c = np.clip(directions[:, 2], -1.0, 1.0)
    i = np.clip(((c + 1.0) * 0.5 * THETA_BINS).astype(int), 0, THETA_BINS - 1)
    phi = np.mod(np.arctan2(directions[:, 1], directions[:, 0]), 2.0 * np.pi)
    j = np.clip((phi / (2.0 * np.pi) * PHI_BINS).astype(int), 0, PHI_BINS - 1)
    return i, j


def chi_square_directions(directions, pdf, n_total, levels=LEVELS):
    """(statistic, p-value, expected mass) of ``directions`` (the non-delta samples of n_total draws) against ``pdf``.

    ``pdf(d)`` is the sampler's solid-angle density at unit directions (M, 3); the density may
    integrate to less than 1 when some draws go to delta lobes or fail; those are not in ``directions``.
    ``levels``: the cells' quadrature refinement (a lobe grazing the horizon is a degree wide).
    """
    expected = cell_integrals(pdf, n_total, levels) * n_total
    i, j = cell_of(directions)
    observed = np.zeros((THETA_BINS, PHI_BINS))
    np.add.at(observed, (i, j), 1.0)
    e, o = expected.ravel(), observed.ravel()
    keep = e >= MIN_EXPECTED
    e_pool, o_pool = e[~keep].sum(), o[~keep].sum()
    e_cells, o_cells = list(e[keep]), list(o[keep])
    if e_pool > 0 or o_pool > 0:
        e_cells.append(max(e_pool, 1e-12))
        o_cells.append(o_pool)
    e_cells, o_cells = np.array(e_cells), np.array(o_cells)
    # the sampled mass may differ from the integral by the quadrature's error: the test is of the shape
    statistic = float(np.sum((o_cells - e_cells) ** 2 / e_cells))
    dof = len(e_cells) - 1
    return statistic, float(stats.chi2.sf(statistic, dof)), float(expected.sum() / n_total)
