import sys

import numpy as np

sys.path.insert(0, ".")
from proto import L_of, Ldot, params

from analysis.certificate.system import rate_system, start_state


def failed_speed(sy, w0, t):
    v = sy.vehicle
    m = v.motor
    r = v.rotors
    n = v.n_rotors
    j = sy.working - 1
    out = np.zeros(n)
    for i in range(n):
        if i == j:
            continue
        c = 0.0 if sy.failure_mode == "coast" else 1.0
        a_att = 0.0 if sy.failure_mode == "prop-loss" else 1.0
        J = r.bell_inertia[i] if sy.failure_mode == "prop-loss" else r.inertia[i]
        al = (c * m.torque_constant**2 / m.resistance + m.friction) / J
        be = a_att * r.drag_coefficient[i] / J
        if al > 0:
            e = np.exp(-al * t)
            out[i] = al * w0[i] * e / (al + be * w0[i] * (1 - e))
        else:
            out[i] = w0[i] / (1 + be * w0[i] * t)
    return out


gs = sys.argv[1]
G = float(sys.argv[2])
kw = eval(sys.argv[3]) if len(sys.argv) > 3 else {}
sy = rate_system("minnie", (2, 3, 4), gs, G, "brake")
P = params(sy)
st = start_state(sy, **kw)
N = 2000
rng = np.random.default_rng(0)
L = np.repeat(L_of(P, st.x), N, 0)
dt = 5e-4
T = 10.0
hold = rng.choice([0.02, 0.05, 0.1, 0.3, 1.0], N)
wmax = 3030.2
lev = rng.uniform(0, 1, N)
mx = np.zeros((N, 3))
zlo = np.full(3, np.inf)
zhi = -zlo.copy()
acc = np.zeros((N, 3))
accin = np.zeros(3)
best = np.full(N, np.inf)
tin = np.full(N, np.inf)
Iinv = np.linalg.inv(P["I"])
wstar = sy.w_star
om_s = sy.omega_star
sc = sy.scale[0]
t = 0.0
nxt = np.zeros(N)
while t < T:
    sw = t >= nxt
    lev[sw] = np.where(rng.uniform(size=sw.sum()) < 0.5, rng.choice([0, 1], sw.sum()), rng.uniform(size=sw.sum()))
    nxt[sw] = t + hold[sw] * rng.uniform(0.5, 1.5, sw.sum())
    w1 = lev * wmax

    def W(tt, w1=w1):
        wf = failed_speed(sy, st.x[3:], tt)
        Wm = np.repeat(wf[None], N, 0)
        Wm[:, 0] = w1
        return Wm

    k1 = Ldot(P, L, W(t))
    k2 = Ldot(P, L + dt / 2 * k1, W(t + dt / 2))
    k3 = Ldot(P, L + dt / 2 * k2, W(t + dt / 2))
    k4 = Ldot(P, L + dt * k3, W(t + dt))
    L = L + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t += dt
    Wn = W(t)
    hz = Wn @ (P["s"] * P["J"])
    om = (L - hz[:, None] * np.array([0, 0, 1.0])) @ Iinv.T
    mx = np.maximum(mx, np.abs(om))
    z = L / np.diag(P["I"])
    zlo = np.minimum(zlo, z.min(0))
    zhi = np.maximum(zhi, z.max(0))
    acc = np.maximum(acc, np.abs(k4) / np.diag(P["I"]))
    # distance to projected target: rates only approx
    dd = np.linalg.norm(om - om_s, axis=1) / sc
    best = np.minimum(best, dd)
    tin = np.where((dd < 0.2) & np.isinf(tin), t, tin)
print(gs, G, kw, "max |p|,|q|,|r| quantiles 50/90/100:", np.percentile(mx, [50, 90, 100], axis=0).round(0).tolist())
print("closest approach (rates, scaled):", np.sort(best)[:5].round(3), "n within 0.2:", (best < 0.2).sum())

print("first entry times:", np.sort(tin)[:8].round(2))
sel = np.isfinite(tin)
print("max |p|,|q|,|r| along entering runs", mx[sel].max(0).round(0) if sel.any() else None)

print("z range lo", zlo.round(0), "hi", zhi.round(0))
print("accel quantiles 50/90/99/100", np.percentile(acc, [50, 90, 99, 100], axis=0).round(0).tolist())
print("accel max along entering runs", acc[np.isfinite(tin)].max(0).round(0) if np.isfinite(tin).any() else None)
