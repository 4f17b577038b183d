"""Prototype: reduced (L, w) dynamics in numpy, checks against RateSystem.rhs, envelope sims."""

import numpy as np

from analysis.certificate.system import rate_system
from relaxhover.plant import gyro_factor


def params(sy):
    v = sy.vehicle
    r = v.rotors
    n = v.n_rotors
    j = sy.working - 1
    mode = sy.failure_mode
    J = np.array(r.inertia, float).copy()
    k = np.array(r.thrust_coefficient, float).copy()
    d = np.array(r.drag_coefficient, float).copy()
    for i in range(n):
        if i != j and mode == "prop-loss":
            J[i] = r.bell_inertia[i]
            k[i] = 0
            d[i] = 0
    return dict(
        I=np.array(v.inertia, float),
        G=np.array(v.rotational_damping, float),
        sig=gyro_factor(sy.gyro_sign),
        pos=np.array(r.position, float),
        s=np.array(r.spin, float),
        J=J,
        k=k,
        d=d,
        j=j,
    )


def Ldot(P, L, w):
    """L: (N,3), w: (N,n) all rotor speeds."""
    I = P["I"]  # noqa: E741
    hz = w @ (P["s"] * P["J"])
    om = np.linalg.solve(I, (L - hz[:, None] * np.array([0, 0, 1.0])).T).T
    T = w**2 * P["k"]
    mt = np.stack([-(T @ P["pos"][:, 1]), T @ P["pos"][:, 0], np.zeros(len(L))], 1)
    mt[:, 2] = -(w**2 @ (P["s"] * P["d"]))
    Iom = om @ I.T
    gyro = P["sig"] * np.cross(om, hz[:, None] * np.array([0, 0, 1.0]))
    return mt - P["G"] * om - np.cross(om, Iom) + gyro


def L_of(P, x):
    x = np.atleast_2d(x)
    om = x[:, :3]
    w = x[:, 3:]
    return om @ P["I"].T + (w @ (P["s"] * P["J"]))[:, None] * np.array([0, 0, 1.0])


if __name__ == "__main__":
    for mode in ["brake", "coast", "prop-loss"]:
        for gs in ["physical", "paper"]:
            sy = rate_system("minnie", (2, 3, 4), gs, 0.0019, mode)
            P = params(sy)
            rng = np.random.default_rng(1)
            x = (
                rng.uniform(-1, 1, (50, 7)) * np.r_[300, 300, 300, 0, 0, 0, 0]
                + np.c_[np.zeros((50, 3)), rng.uniform(0, 3000, (50, 4))]
            )
            u = rng.uniform(0, 1, 50)
            xd = sy.rhs(x, u)
            # dL/dt numerically = I om_dot + sum s J w_dot
            Ld_full = xd[:, :3] @ P["I"].T + (xd[:, 3:] @ (P["s"] * P["J"]))[:, None] * np.array([0, 0, 1.0])
            err = np.max(np.abs(Ld_full - Ldot(P, L_of(P, x), x[:, 3:]))) / np.max(np.abs(Ld_full))
            print(mode, gs, "rel err", err)
