"""A chi-square test of a sampler of directions on the sphere against its density (the 2-D companion of samplerstats.py).

The sphere is cut into THETA_BINS x PHI_BINS cells, even in cos(theta) and phi
about a frame's z axis (equal solid angles). Each cell's expected count is the
density integrated over it by a midpoint rule of CELL_POINTS^2 points; cells
expected to hold fewer than MIN_EXPECTED samples are pooled, as pbrt's and
Mitsuba's chi-square tests pool them, and the pooled remainder is one more cell.
"""

import numpy as np
from scipy import stats

THETA_BINS = 16
PHI_BINS = 32
CELL_POINTS = 8
MIN_EXPECTED = 5.0


def cell_directions(points=CELL_POINTS):
    """Directions (THETA_BINS, PHI_BINS, points^2, 3) at each cell's midpoint-rule nodes, and the solid angle of a node."""
    c = (np.arange(THETA_BINS * points) + 0.5) / (THETA_BINS * points) * 2.0 - 1.0
    phi = (np.arange(PHI_BINS * points) + 0.5) / (PHI_BINS * points) * 2.0 * np.pi
    cc, pp = np.meshgrid(c, phi, indexing="ij")
    s = np.sqrt(np.clip(1.0 - cc * cc, 0.0, 1.0))
    d = np.stack([s * np.cos(pp), s * np.sin(pp), cc], axis=-1)
    d = d.reshape(THETA_BINS, points, PHI_BINS, points, 3).transpose(0, 2, 1, 3, 4).reshape(THETA_BINS, PHI_BINS, points * points, 3)
    node = 4.0 * np.pi / (THETA_BINS * PHI_BINS * points * points)
    return d, node


def cell_of(directions):
    """The cell (theta index, phi index) of unit directions (N, 3)."""
    c = np.clip(directions[:, 2], -1.0, 1.0)
    i = np.clip(((c + 1.0) * 0.5 * THETA_BINS).astype(int), 0, THETA_BINS - 1)
    phi = np.mod(np.arctan2(directions[:, 1], directions[:, 0]), 2.0 * np.pi)
    j = np.clip((phi / (2.0 * np.pi) * PHI_BINS).astype(int), 0, PHI_BINS - 1)
    return i, j


def chi_square_directions(directions, pdf, n_total):
    """(statistic, p-value, expected mass) of ``directions`` (the non-delta samples of n_total draws) against ``pdf``.

    ``pdf(d)`` is the sampler's solid-angle density at unit directions (M, 3); the density may
    integrate to less than 1 when some draws go to delta lobes or fail; those are not in ``directions``.
    """
    nodes, node = cell_directions()
    density = pdf(nodes.reshape(-1, 3)).reshape(nodes.shape[:3])
    expected = density.sum(axis=2) * node * n_total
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
