"""The paper's reported contact-force figures (Table 2) and its eq. (93), in one place.

Eq. (93) compares the uncontrolled (u) and the controlled (c) contact force::

    mu_F     = (mu_c - mu_u) / mu_u              (mean change)
    lambda_F = (lambda_u - lambda_c) / lambda_u  (standard-deviation reduction)

mu_F sign: eq. (93) is printed as (mu_u - mu_c) / mu_u, which with the paper's own Table 2
means (-29.570 N, -29.876 N) gives -1.035 %, while the paper reports +1.036 %. The sign used
here, the only one in this code base, reproduces the reported value: mu_F > 0 when the mean
grows in magnitude (toward F~ = -30 N here). Functions return fractions; the table holds
the paper's printed numbers (N and %). ROS-free.
"""

from __future__ import annotations

#: The paper's Table 2: contact-force mean and population standard deviation [N] without and
#: with the optimal feedforward, and the eq. (93) changes [%] as printed.
PAPER_TABLE2 = {'uncontrolled_mean': -29.570, 'uncontrolled_std': 15.602,
                'controlled_mean': -29.876, 'controlled_std': 2.798,
                'mu_F': 1.036, 'lambda_F': 82.064}


def mean_change(mean_uncontrolled: float, mean_controlled: float) -> float:
    """mu_F of eq. (93) as a fraction: (mean_c - mean_u) / mean_u (NaN if mean_u = 0)."""
    if mean_uncontrolled == 0.0:
        return float('nan')
    return (mean_controlled - mean_uncontrolled) / mean_uncontrolled


def std_reduction(std_uncontrolled: float, std_controlled: float) -> float:
    """lambda_F of eq. (93) as a fraction: (std_u - std_c) / std_u (NaN if std_u = 0)."""
    if std_uncontrolled == 0.0:
        return float('nan')
    return (std_uncontrolled - std_controlled) / std_uncontrolled
