"""Quickstart: a relaxed-hover equilibrium, its linearization and a closed-loop run of the passive controller."""

import relaxhover as rh

veh = rh.load_vehicle("minnie")  # bundled vehicle, or a path to a TOML file
eq = rh.solve_equilibrium(veh, failed=(2, 4))  # relaxed hover after losing motors 2 and 4
print(f"spin rate {eq.spin_rate:.1f} rad/s, rotor speeds {eq.rotor_speed.round(0)} rad/s")
lin = rh.linearize(veh, eq)  # python-control StateSpace in lin.sys
print(lin.state_names, lin.controllable_attitude)
res = rh.simulate(veh, scenario="double", duration=4.0)  # passive INDI/WLS, motors 2 and 4 fail at 1 s
print(f"altitude loss {res.summary['max_altitude_loss']:.2f} m, lost: {res.summary['lost']}")
res.to_npz("double.npz")  # arrays + double.meta.json
