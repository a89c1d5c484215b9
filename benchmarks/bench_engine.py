"""Engine speed: the nominal closed loop (512 Hz control, 8 s) three ways, side by side.

1. the straightforward implementation a user would write: the model as a Python ODE
   function, scipy ``solve_ivp`` (RK45, default tolerances) between control ticks, the
   autopilot (reference, PD, float biquad) in plain Python, true attitude feedback;
2. this engine, one run (same closed loop, plus the IMU, estimator and mocap it always
   emulates);
3. this engine over 1000 runs in one vectorised batch (and again with numpy's
   transparent-huge-page advice, ``EngineSettings.huge_pages``, to show what it costs here);

and, as the floor of (3) on this machine, what two of its parts alone cost at that size:
the plant's RK4 steps (no sensors, no autopilot, no recording) and drawing the IMU's
standard normals. Also the peak memory of (3) (numpy buffers, traced).

Then the RoboBee (wingbeat-resolved, 120 Hz, 200 RK4 steps per wingbeat): the plant's
cost per wingbeat and per model evaluation, and its closed loop with the wingbeat regulator
(one run; the regulator's numpy step once per wingbeat), as sim-s per wall-s against real
time, and a batch of runs of that closed loop in one compiled loop, parallel over runs
(``fly_regulated_batch``).

Prints medians and the ratios, then one JSON line per headline figure. Compile time
(numba, first call) is measured separately and excluded from the rates.
Usage: python benchmarks/bench_engine.py [--runs 1000] [--repeat 3] [--robobee-only]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
import tracemalloc
from dataclasses import replace

import numba
import numpy as np
from scipy.integrate import solve_ivp

from flapping_sil.engine.batch import EngineSettings, simulate
from flapping_sil.engine.scenario import build_runs, load_scenario
from flapping_sil.models.kernels import rk4_step
from flapping_sil.models.nimble import hover_state
from flapping_sil.sensors import imu as imu_mod
from flapping_sil.sensors.rng import fill_standard_normals, seed_state
from flapping_sil.paths import config_dir

RATE = 512.0
DURATION = 8.0


def user_solve_ivp_loop(params, ap, pitch_sp: np.ndarray, freq_sp: np.ndarray) -> np.ndarray:
    """What a user writes first: ODE in Python, solve_ivp between ticks (Kajak §3)."""
    m, inertia, bx, bz = params.mass, params.inertia_yy, params.drag_bx, params.drag_bz
    lw, lz, g, c1, c2 = params.hinge_to_cop, params.cop_above_com, params.gravity, params.thrust_c1, params.thrust_c2
    wn, zeta, tau, cc = params.dihedral_omega_n, params.dihedral_zeta, params.flapping_tau, params.dihedral_correction
    lim = math.radians(params.dihedral_limit_deg)

    def rhs(t, s, gam_cmd, f_cmd):
        x, z, u, w, th, q, gam_s, gam_rate, f = s
        gam = gam_s + cc * u
        ld, lwc = lw * math.sin(gam), lw * math.cos(gam)
        thrust = 2 * max(c1 * f + c2, 0.0)
        known = -bx * f * (u + lz * q - lwc * gam_rate)
        u_dot = (m * (-q * w + g * math.sin(th)) + known) / (m - bx * f * lwc * cc)
        fx = -bx * f * (u + lz * q - lwc * (gam_rate + cc * u_dot))
        fz = -bz * f * (w + ld * q) + thrust
        return [u * math.cos(th) + w * math.sin(th), -u * math.sin(th) + w * math.cos(th), u_dot,
                q * u - g * math.cos(th) + fz / m, q, (lz * fx + ld * fz) / inertia, gam_rate,
                wn * wn * (gam_cmd - gam_s) - 2 * zeta * wn * gam_rate, (f_cmd - f) / tau]

    omega, zr = ap.reference.omega, ap.reference.zeta
    max_qdot = ap.reference.max_qdot
    kp, kd, cmd_max = ap.pd.kp, ap.pd.kd, ap.pd.cmd_max
    k = math.tan(math.pi * ap.command_filter.cutoff_hz / RATE)
    qf = 1 / math.sqrt(2)
    pnorm = k * k + k / qf + 1
    a1, a2 = 2 * (k * k - 1) / pnorm, (k * k - k / qf + 1) / pnorm
    b0 = k * k / pnorm
    b1, b2 = 2 * b0, b0
    hover = (0.5 * m * g - c2) / c1
    s = np.array([0, 0, 0, 0, 0, 0, 0, 0, hover], dtype=float)
    th_ref = q_ref = a_ref = 0.0
    xi1 = xi2 = yo1 = yo2 = 0.0
    dt = 1 / RATE
    theta = np.empty(len(pitch_sp))
    for i in range(len(pitch_sp)):
        theta[i] = s[4]
        th_ref += q_ref * dt
        q_ref += a_ref * dt
        a_ref = min(max(-2 * zr * omega * q_ref - omega ** 2 * (th_ref - pitch_sp[i]), -max_qdot), max_qdot)
        raw = min(max(kp * (th_ref - s[4]) + kd * (q_ref - s[5]), -cmd_max), cmd_max)
        filt = b0 * raw + b1 * xi1 + b2 * xi2 - a1 * yo1 - a2 * yo2
        xi2, xi1, yo2, yo1 = xi1, raw, yo1, filt
        sol = solve_ivp(rhs, (i * dt, (i + 1) * dt), s, args=(min(max(filt, -lim), lim), freq_sp[i]))
        s = sol.y[:, -1]
    return theta


def plant_only_kernel():
    """RK4 steps of every run with the command held: the plant's share of a batch tick."""
    @numba.njit(parallel=True)
    def run(kind, x, cmd, p, n_ticks, dt, n_out):
        for r in numba.prange(x.shape[0]):
            work = np.empty((5, x.shape[1]))
            y = np.empty(n_out)
            for _ in range(n_ticks):
                rk4_step(kind, x[r], cmd[r], p[r], dt, 1, work, y)

    return run


def imu_normals_kernel():
    """The IMU's 12 normals per run per tick, drawn as the batch kernel draws them."""
    @numba.njit(parallel=True)
    def run(states, n_ticks):
        for r in numba.prange(states.shape[0]):
            z = np.empty(imu_mod.IMU_N_NOISE)
            for _ in range(n_ticks):
                fill_standard_normals(states[r], z)
    return run


def timed(fn, repeat: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def robobee(repeat: int) -> None:
    """The RoboBee's plant and closed loop (module docstring)."""
    from flapping_sil.analysis import robobee_control, robobee_trim
    from flapping_sil.analysis.wingbeat import flow
    from flapping_sil.engine.robobee_loop import fly_regulated, fly_regulated_batch
    from flapping_sil.models import robobee as rb

    model = rb.default_model()
    plant = rb.RoboBeePlant(model)
    period = model.period
    set_point = robobee_trim.hover_set_point(model)
    gains = robobee_control.design_regulator(model, set_point).gains
    wingbeats = 240                                   # 2 s
    flow(plant, set_point.state, set_point.cmd, period, period / 200)          # compile
    fly_regulated(model, gains, set_point.state, 2)
    runs = 16
    starts = np.tile(set_point.state, (runs, 1))
    fly_regulated_batch(model, gains, starts, 2)
    t_plant, _ = timed(lambda: flow(plant, set_point.state, set_point.cmd, wingbeats * period, period / 200),
                       repeat)
    t_loop, _ = timed(lambda: fly_regulated(model, gains, set_point.state, wingbeats), repeat)
    t_batch, _ = timed(lambda: fly_regulated_batch(model, gains, starts, wingbeats), repeat)
    xdot = np.empty(plant.n_state)
    y = np.empty(plant.n_output)
    x = set_point.state.copy()
    evals = 20000
    t_eval, _ = timed(lambda: [plant.evaluate(x, set_point.cmd, plant.params, xdot, y) for _ in range(evals)], repeat)
    sim = wingbeats * period
    per_wingbeat = t_plant / wingbeats
    print(f"RoboBee: {wingbeats} wingbeats ({sim:.1f} s) at 120 Hz, 200 RK4 steps per wingbeat (800 evaluations)")
    print(f"    plant alone          : {per_wingbeat * 1e6:7.0f} µs per wingbeat ({sim / t_plant:6.1f} sim-s/s, "
          f"{sim / t_plant:.1f}x real time)")
    print(f"    one model evaluation : {t_eval / evals * 1e6:7.2f} µs from Python (the compiled loop: "
          f"{per_wingbeat / 800 * 1e6:.2f} µs)")
    print(f"    closed loop (regulator at 960 Hz ticks, 8 per wingbeat): {t_loop / wingbeats * 1e6:7.0f} µs per "
          f"wingbeat ({sim / t_loop:6.1f} sim-s/s); the ticks' Python calls cost "
          f"{(t_loop - t_plant) / wingbeats * 1e6:.0f} µs of it")
    print(f"    batch of {runs} closed loops (parallel over runs): {t_batch * 1e3:7.0f} ms "
          f"({runs * sim / t_batch:6.1f} sim-s/s, {runs * t_loop / t_batch:.2f}x the one-run loop's rate)")
    print(json.dumps({"metric": "robobee_batch_sim_seconds_per_wall_second", "value": round(runs * sim / t_batch, 1),
                      "unit": "sim-s/s", "runs": runs}))
    print(json.dumps({"metric": "robobee_plant_us_per_wingbeat", "value": round(per_wingbeat * 1e6), "unit": "us"}))
    print(json.dumps({"metric": "robobee_plant_real_time_factor", "value": round(sim / t_plant, 1), "unit": "x",
                      "target": 1}))
    print(json.dumps({"metric": "robobee_closed_loop_real_time_factor", "value": round(sim / t_loop, 1),
                      "unit": "x"}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--robobee-only", action="store_true", help="only the RoboBee's figures")
    args = parser.parse_args()
    if args.robobee_only:
        robobee(args.repeat)
        return

    scenario = load_scenario(config_dir() / "scenarios" / "step_30_nominal.yaml")
    n_ticks = int(DURATION * RATE)
    settings = scenario.settings()
    single = build_runs(scenario, repeats=1)
    # The user's loop and the engine fly the same nominal run (no initial perturbation).
    ap = single[0].autopilot
    pitch_sp = single[0].setpoints["pitch_sp"]
    freq_sp = single[0].setpoints["freq_sp"]
    pitch_sp = np.concatenate([pitch_sp, np.full(max(0, n_ticks - len(pitch_sp)), pitch_sp[-1])])
    freq_sp = np.concatenate([freq_sp, np.full(max(0, n_ticks - len(freq_sp)), freq_sp[-1])])
    # Truth attitude feedback in both, as the user's loop has no sensor models.
    nominal = replace(single[0], initial_state=hover_state(single[0].plant.record),
                      autopilot=replace(ap, attitude_source="truth"),
                      setpoints={**single[0].setpoints, "pitch_sp": pitch_sp, "freq_sp": freq_sp,
                                 "dihedral_sp": np.zeros(n_ticks), "mode": np.zeros(n_ticks)})

    t0 = time.perf_counter()
    simulate([nominal], 4, settings, progress=False)
    compile_s = time.perf_counter() - t0

    t_ivp, theta_ivp = timed(lambda: user_solve_ivp_loop(nominal.plant.record, ap, pitch_sp, freq_sp),
                             max(1, args.repeat - 1))
    t_single, res = timed(lambda: simulate([nominal], n_ticks, settings, progress=False), 5 * args.repeat)
    theta_engine = res["theta"][0]
    agreement = float(np.max(np.abs(theta_engine - theta_ivp)))

    batch = [replace(nominal, seed=i) for i in range(args.runs)]
    batch_settings = EngineSettings(substeps=settings.substeps, record_every=8)
    t_batch, _ = timed(lambda: simulate(batch, n_ticks, batch_settings, progress=False), args.repeat)
    huge = replace(batch_settings, huge_pages=True)          # numpy's default page advice
    t_batch_huge, _ = timed(lambda: simulate(batch, n_ticks, huge, progress=False), args.repeat)

    # peak memory of one batch (numpy's buffers are traced), measured apart from the timing
    tracemalloc.start()
    simulate(batch, n_ticks, batch_settings, progress=False)
    peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()

    plant = nominal.plant
    kernel = plant_only_kernel()
    xs = np.tile(nominal.initial_state, (args.runs, 1))
    cmds = np.tile([0.0, freq_sp[0], freq_sp[0]], (args.runs, 1))
    ps = np.tile(plant.params, (args.runs, 1))
    kernel(plant.kind, xs.copy(), cmds, ps, 2, 1 / RATE, plant.n_output)
    t_plant, _ = timed(lambda: kernel(plant.kind, xs.copy(), cmds, ps, n_ticks, 1 / RATE, plant.n_output), args.repeat)
    states = np.stack([seed_state(i) for i in range(args.runs)])
    noise_kernel = imu_normals_kernel()
    noise_kernel(states.copy(), 2)
    t_noise, _ = timed(lambda: noise_kernel(states.copy(), n_ticks), args.repeat)

    ratio = t_ivp / t_single
    rate_batch = args.runs * DURATION / t_batch
    print(f"closed loop: {DURATION} s at {RATE:.0f} Hz ({n_ticks} ticks); numba compile {compile_s:.1f} s (excluded)")
    print(f"(1) solve_ivp loop     : {t_ivp * 1e3:9.1f} ms  ({DURATION / t_ivp:8.1f} sim-s/s)")
    print(f"(2) engine, one run    : {t_single * 1e3:9.1f} ms  ({DURATION / t_single:8.1f} sim-s/s)  "
          f"{ratio:.1f}x faster than (1)")
    print(f"(3) engine, {args.runs} runs : {t_batch * 1e3:9.1f} ms  ({rate_batch:8.0f} sim-s/s, recording every 8th tick)")
    print(f"    (3) with numpy's transparent-huge-page advice (huge_pages=True): {t_batch_huge * 1e3:.1f} ms "
          f"({args.runs * DURATION / t_batch_huge:.0f} sim-s/s), {t_batch_huge / t_batch:.2f}x the time")
    print(f"    peak memory of (3): {peak_mb:.0f} MB ({peak_mb * 2**20 / (args.runs * n_ticks):.0f} bytes per run-tick)")
    print(f"    floor of (3): plant RK4 alone {t_plant * 1e3:.0f} ms ({args.runs * DURATION / t_plant:.0f} sim-s/s), "
          f"IMU normals alone {t_noise * 1e3:.0f} ms ({args.runs * DURATION / t_noise:.0f} sim-s/s)")
    print(f"max |θ_engine − θ_solve_ivp| = {math.degrees(agreement):.2e} deg (same closed loop, different integrators)")
    print(json.dumps({"metric": "single_vs_solve_ivp", "value": round(ratio, 1), "unit": "x", "target": 20}))
    print(json.dumps({"metric": "batch_sim_seconds_per_wall_second", "value": round(rate_batch),
                      "unit": "sim-s/s", "target": 10000, "runs": args.runs}))
    print(json.dumps({"metric": "batch_huge_page_advice_time_ratio", "value": round(t_batch_huge / t_batch, 2),
                      "unit": "x"}))
    print(json.dumps({"metric": "batch_peak_memory", "value": round(peak_mb), "unit": "MB", "runs": args.runs}))
    print(json.dumps({"metric": "batch_floor_plant_rk4_only", "value": round(args.runs * DURATION / t_plant),
                      "unit": "sim-s/s", "runs": args.runs}))
    print(json.dumps({"metric": "batch_floor_imu_noise_only", "value": round(args.runs * DURATION / t_noise),
                      "unit": "sim-s/s", "runs": args.runs}))
    print(json.dumps({"metric": "theta_agreement_vs_solve_ivp", "value": math.degrees(agreement), "unit": "deg"}))
    robobee(args.repeat)


if __name__ == "__main__":
    main()
