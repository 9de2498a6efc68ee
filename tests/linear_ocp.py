"""Test oracle: a linear discrete system with the pantograph problem's cost form.

Used by tests/test_optimizer.py to check the optimizer and the adjoint against exact
linear-quadratic optima (normal equations, Riccati recursion); with the central differences
the gradient tests of the optimizer and the multirate problem share.
"""

import numpy as np

from panto_control.ocp.cost import QuadraticCost


class LinearOCP:
    """A linear discrete system with the same cost form, for verification.

    z_{k+1} = A z_k + B u_k + w_k, F_k = C z_k + D_k, cost of :class:`QuadraticCost`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Step matrix (e.g. the RK4 map of a linear ODE).
    B : ndarray, shape (n,)
        Input column of the step.
    C : ndarray, shape (n,)
        Force output row.
    z0 : ndarray, shape (n,)
    cost : QuadraticCost
    dt : float
    N : int
    w : ndarray, shape (N, n), optional
        Known disturbance per step (default zero).
    D : ndarray, shape (N+1,), optional
        Known force offset per node (default zero).
    """

    def __init__(self, A, B, C, z0, cost: QuadraticCost, dt, N, w=None, D=None):
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.C = np.asarray(C, dtype=float)
        self.z0 = np.asarray(z0, dtype=float)
        self.cost_function = cost
        self.dt = float(dt)
        self.N = int(N)
        n = self.A.shape[0]
        self.w = np.zeros((self.N, n)) if w is None else np.asarray(w, dtype=float)
        self.D = np.zeros(self.N + 1) if D is None else np.asarray(D, dtype=float)
        self._Jz = np.ascontiguousarray(np.broadcast_to(self.A, (self.N, n, n)))
        self._Ju = np.ascontiguousarray(np.broadcast_to(self.B, (self.N, n)))
        self._dF = np.ascontiguousarray(np.broadcast_to(self.C, (self.N + 1, n)))

    @property
    def size(self) -> int:
        return self.N

    def simulate(self, u):
        """States Z (N+1, n) and outputs F (N+1,)."""
        Z = np.empty((self.N + 1, self.A.shape[0]))
        Z[0] = self.z0
        for k in range(self.N):
            Z[k + 1] = self.A @ Z[k] + self.B * u[k] + self.w[k]
        return Z, Z @ self.C + self.D

    def cost(self, u) -> float:
        u = np.asarray(u, dtype=float)
        Z, F = self.simulate(u)
        return self.cost_function.value(Z, u, F, self.dt)

    def cost_and_gradient(self, u):
        from panto_control.ocp.adjoint import adjoint_gradient

        u = np.asarray(u, dtype=float)
        Z, F = self.simulate(u)
        J = self.cost_function.value(Z, u, F, self.dt)
        return J, adjoint_gradient(self.cost_function, Z, u, F, self._dF, self._Jz, self._Ju,
                                   self.dt)


def central_differences(cost, u, h):
    """Central finite-difference gradient of ``cost`` at u (N,), step h [N]; (N,)."""
    grad = np.empty_like(u)
    for k in range(u.size):
        e = np.zeros_like(u)
        e[k] = h
        grad[k] = (cost(u + e) - cost(u - e)) / (2.0 * h)
    return grad
