"""A small catenary (two spans) for the control tests, assembled here independently.

Contact and messenger wires: Euler-Bernoulli beams under tension, Hermite cubic elements
(bending + geometric stiffness, consistent mass); droppers: springs between the wires at the
nodes nearest 4.5 + 5.75 j m in each span, with lumped end masses; a steady-arm mass on the
contact wire at the middle support; messenger fixed at every support, contact wire pinned at
the two ends; Rayleigh damping. The reference line's values (issue text of the elastic
catenary), on a coarser mesh (1 m elements).
"""

import numpy as np

from panto_control.ocp.line_model import LinearLine


def _beam(le, tension, ei, rho_a):
    k_b = ei / le ** 3 * np.array([[12, 6 * le, -12, 6 * le],
                                   [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                   [-12, -6 * le, 12, -6 * le],
                                   [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
    k_g = tension / (30 * le) * np.array([[36, 3 * le, -36, 3 * le],
                                          [3 * le, 4 * le ** 2, -3 * le, -le ** 2],
                                          [-36, -3 * le, 36, -3 * le],
                                          [3 * le, -le ** 2, -3 * le, 4 * le ** 2]])
    m = rho_a * le / 420 * np.array([[156, 22 * le, 54, -13 * le],
                                     [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                                     [54, 13 * le, 156, -22 * le],
                                     [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]])
    return k_b + k_g, m


def hermite(xi, le):
    """Hermite shape values and x-slopes at xi in [0, 1] of an element of length le."""
    N = np.array([1 - 3 * xi ** 2 + 2 * xi ** 3, le * (xi - 2 * xi ** 2 + xi ** 3),
                  3 * xi ** 2 - 2 * xi ** 3, le * (-xi ** 2 + xi ** 3)])
    dN = np.array([-6 * xi + 6 * xi ** 2, le * (1 - 4 * xi + 3 * xi ** 2),
                   6 * xi - 6 * xi ** 2, le * (-2 * xi + 3 * xi ** 2)]) / le
    return N, dN


def small_catenary(h, spans=2, span=55.0, le=1.0, x0=10.0, speed=83.333,
                   contact_tension=20e3, dropper_k=1e5, presag=0.0, matrices=False):
    """The two-span line as a LinearLine at step h (or its dense (M, C, K, contact) parts)."""
    length = spans * span
    nodes = int(round(length / le)) + 1
    n_full = 4 * nodes                                     # 2 wires x (w, w') per node
    K = np.zeros((n_full, n_full))
    M = np.zeros((n_full, n_full))
    wires = ((contact_tension, 195.0, 1.35), (16e3, 100.0, 1.07))
    for c, (tension, ei, rho_a) in enumerate(wires):
        ke, me = _beam(le, tension, ei, rho_a)
        for e in range(nodes - 1):
            dof = [2 * (c * nodes + e) + i for i in range(4)]
            K[np.ix_(dof, dof)] += ke
            M[np.ix_(dof, dof)] += me
    for s in range(spans):
        for j in range(9):
            i = int(round((s * span + 4.5 + 5.75 * j) / le))
            wc, wm = 2 * i, 2 * (nodes + i)
            K[np.ix_([wc, wm], [wc, wm])] += dropper_k * np.array([[1, -1], [-1, 1]])
            M[wc, wc] += 0.165 + 0.0975
            M[wm, wm] += 0.117 + 0.0975
    supports = [int(round(s * span / le)) for s in range(spans + 1)]
    for i in supports[1:-1]:
        M[2 * i, 2 * i] += 1.0                             # steady arm
    fixed = {2 * (nodes + i) for i in supports} | {2 * supports[0], 2 * supports[-1]}
    free = np.array([i for i in range(n_full) if i not in fixed])
    where = -np.ones(n_full, dtype=np.int64)
    where[free] = np.arange(free.size)
    M, K = M[np.ix_(free, free)], K[np.ix_(free, free)]
    C = 0.0125 * M + 1e-4 * K

    def contact(x):
        e = min(int(x // le), nodes - 2)
        N, dN = hermite(x / le - e, le)
        full = where[2 * e + np.arange(4)]
        keep = full >= 0
        return full[keep], N[keep], dN[keep]

    def profile(x):
        xs = (x % span) / span
        return (-presag * np.sin(np.pi * xs) ** 2,
                -presag * np.pi / span * np.sin(2 * np.pi * xs))

    if matrices:
        return M, C, K, contact, profile
    return LinearLine(M, K, h, contact, alpha=0.0125, beta=1e-4, x0=x0, speed=speed,
                      profile=profile)
