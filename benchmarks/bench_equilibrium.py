"""Time the relaxed-hover equilibrium solver (targets: < 50 ms per solve, < 5 s for --all).

Prints, in one run: the first call per failure set (includes building the CasADi/IPOPT solver),
repeated calls (solver cached), and the whole ``--all`` sweep, for minnie and both gyro signs.

    python benchmarks/bench_equilibrium.py
"""

import time

from relaxhover import load_vehicle
from relaxhover.equilibrium import clear_problem_cache, solve_all, solve_equilibrium


def timed(fn, repeat=1):
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = fn()
    return (time.perf_counter() - t0) / repeat, out


def main():
    veh = load_vehicle("minnie")
    print(f"{'failed':<10}{'gyro':<10}{'first [ms]':>12}{'cached [ms]':>13}{'starts':>8}  method")
    for gyro in ("physical", "paper"):
        for failed in [(2, 3, 4), (2, 4), (1, 2), (2,), ()]:
            t_first, _ = timed(lambda f=failed, g=gyro: solve_equilibrium(veh, f, gyro_sign=g))
            t_rep, e = timed(lambda f=failed, g=gyro: solve_equilibrium(veh, f, gyro_sign=g), repeat=5)
            method = "Newton" if e.objective == "none" else f"IPOPT {e.objective}"
            label = ",".join(map(str, failed)) or "-"
            print(f"{label:<10}{gyro:<10}{t_first * 1e3:12.1f}{t_rep * 1e3:13.1f}{e.starts:8d}  {method}")
    for gyro in ("physical", "paper"):
        clear_problem_cache()
        t_cold, res = timed(lambda g=gyro: solve_all(veh, gyro_sign=g))
        t_warm, _ = timed(lambda g=gyro: solve_all(veh, gyro_sign=g))
        print(f"--all {gyro}: {len(res)} sets, cold {t_cold:.2f} s (incl. builds), warm {t_warm:.2f} s "
              f"({t_warm / len(res) * 1e3:.0f} ms per set)")  # fmt: skip


if __name__ == "__main__":
    main()
