"""A design as python-control systems, for notebooks and independent checks.

python-control is imported here only, when :meth:`Design.to_control` is called.
The conventions are those of :mod:`hcsynth.control.margins`: the compensator D(z)
maps y to u with u = -D(z) y (r = 0), the loop L(z) = D(z) G(z) is broken at the
plant input, and the closed loop from r to F has unit static gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .margins import compensator_matrix


@dataclass(frozen=True)
class ControlSystems:
    plant: object  # control.StateSpace, continuous G(s) from U to F
    plant_d: object  # its ZOH discretization G(z), dt = Ts
    controller: object  # D(z) from y to u, u = -D(z) y (r = 0)
    loop: object  # L(z) = D(z) G(z), broken at the plant input
    closed_loop: object  # from r to F (plant and AOB, steady-state gain; through the reference filter, if any)


def control_systems(d) -> ControlSystems:
    import control

    ts = d.sample_time
    n = d.order
    G = control.ss(d.plant.A, d.plant.B, d.plant.C, 0.0)
    Gd = control.ss(d.discrete.Phi, d.discrete.Gamma, d.discrete.C, 0.0, ts)
    K, La = d.kalman_gain, d.L_aug
    M = compensator_matrix(d.Phi_a, d.Gamma_a, d.C_a, La, K)
    # w(k+1) = M w(k) + K y(k), u(k) = -(La M w(k) + La K y(k)): D(z) = La M (zI - M)^-1 K + La K
    D = control.ss(M, K, La @ M, La @ K, ts)
    loop = control.series(Gd, D)  # D(z) G(z)
    # closed loop from r on the state [x(k); xa(k)] (xa after the correction at k):
    #   u(k) = Lr r(k) - La xa(k),  x(k+1) = Phi x(k) + Gamma u(k),
    #   xa(k+1) = (I - K C_a)(Phi_a xa(k) + Gamma_a u(k)) + K C x(k+1)
    Phi, Gamma, C = d.discrete.Phi, d.discrete.Gamma, d.discrete.C
    IKC = np.eye(n + 1) - K @ d.C_a
    B_a = IKC @ d.Gamma_a + K @ C @ Gamma  # how u(k) enters xa(k+1)
    A_cl = np.block([[Phi, -Gamma @ La], [K @ C @ Phi, IKC @ d.Phi_a - B_a @ La]])
    B_cl = np.vstack([Gamma, B_a]) * d.Lr
    C_cl = np.hstack([C, np.zeros((1, n + 1))])
    closed = control.ss(A_cl, B_cl, C_cl, 0.0, ts)
    for c in d.reference_filter:  # rf(k) = rf(k-1) + c (r(k) - rf(k-1)): c z / (z - (1 - c)), state rf(k-1)
        closed = control.series(control.ss([[1.0 - c]], [[c]], [[1.0 - c]], [[c]], ts), closed)
    return ControlSystems(plant=G, plant_d=Gd, controller=D, loop=loop, closed_loop=closed)
