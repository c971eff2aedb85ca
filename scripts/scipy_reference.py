#!/usr/bin/env python3
"""The paper's loop as scipy would integrate it: the same piecewise problem as
`hamnet sim --integrator exact` (pendulum Σ1, spring-damper Σ2, u1 = −y2, u2 = ŷ1 held
between the applications hamnet logged), each piece with solve_ivp(DOP853, rtol=atol=1e-10),
ISE/IAE/ITAE of H1 as quadrature states. Used by `cargo bench -p hamnet-cli --bench
sim_vs_scipy`, which writes the pieces (JSON on stdin) and reads one line of JSON back.

stdin: {"zeta": ζ, "k": K, "zeta_c": ζc, "x0": [q, p, x2], "t_end": T,
        "applications": [[t, y1], ...] (the held value from t on), "repeat": n}
stdout: {"ise": …, "iae": …, "itae": …, "seconds_per_run": mean, "best_seconds_per_run": min}
"""
import json
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp


def run(c):
    zeta, k, zc = c["zeta"], c["k"], c["zeta_c"]
    apps = c["applications"]
    t_end = c["t_end"]

    def rhs(t, s, yhat):
        q, p, x2 = s[0], s[1], s[2]
        h1 = 0.5 * p * p + 1.0 - np.cos(q)
        u1 = -k * x2
        return [p, -np.sin(q) - zeta * p + u1, -zc * k * x2 + yhat, h1 * h1, abs(h1), t * abs(h1)]

    s = np.array(list(c["x0"]) + [0.0, 0.0, 0.0])
    yhat = 0.0
    t = 0.0
    for ta, ya in apps:
        if ta > t:
            sol = solve_ivp(rhs, (t, ta), s, method="DOP853", rtol=1e-10, atol=1e-10, args=(yhat,))
            s = sol.y[:, -1]
            t = ta
        yhat = ya
    if t_end > t:
        sol = solve_ivp(rhs, (t, t_end), s, method="DOP853", rtol=1e-10, atol=1e-10, args=(yhat,))
        s = sol.y[:, -1]
    return s


def main():
    c = json.load(sys.stdin)
    n = max(1, int(c.get("repeat", 1)))
    times = []
    for _ in range(n):
        started = time.perf_counter()
        s = run(c)
        times.append(time.perf_counter() - started)
    print(json.dumps({"ise": s[3], "iae": s[4], "itae": s[5],
                      "seconds_per_run": sum(times) / n, "best_seconds_per_run": min(times)}))


if __name__ == "__main__":
    main()
