#!/usr/bin/env python3
"""Time the proposed controller's step (ESO + linearization + ZOH + QP update + solve).

Closed loop on the paper's plant (RK4 substeps, d(t) = [4 sin t, 4, 4] rad/s², Ts = 0.05 s)
with the reference stepping every 5 s, for ``--steps`` steps (default 6000). Prints:

1. p50/p99 of ``EsoMpcController.step()`` as called by the simulator and the SITL, in wall
   time and in this thread's CPU time (the difference is other processes on a shared machine;
   the 1-minute load average is printed with it);
2. p50/p99 of each stage, from a second closed loop that runs the same stages one by one with
   timers in between (checked to give the same inputs as ``step()``, to 1e-12 N·m);
3. on the same QP sequence: a version that rebuilds the OSQP problem each step from
   ``scipy.sparse`` blocks (full variables, OSQP's own scaling: the way a Python user would
   write it), and the same problem through CVXPY with parameters (``--cvxpy-steps``, default
   1000, of the sequence: it is slow; OSQP, without warm start, see ``time_cvxpy``), each as a
   ratio to ours, for the QP stage and for the whole step;
4. the first input's error against the rebuilt problem solved tightly (eps 1e-10).

The last line is one JSON object. BLAS is pinned to one thread.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402
import osqp  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from controller.eso_mpc import EsoMpcController  # noqa: E402
from controller.model import C_OUT, CoaxialAttitudeModel, DiscreteModel, discretize  # noqa: E402
from controller.params import ControllerConfig, MpcConfig, RigidBody  # noqa: E402
from controller.types import Measurement  # noqa: E402

TS = 0.05
SUBSTEPS = 5
REFERENCES = np.array(
    [[0.5, 0.2, 0.4], [-0.3, 0.1, 0.0], [0.2, -0.3, -0.5], [0.0, 0.0, 0.0], [0.4, 0.4, 1.0]]
)


def disturbance(t: float) -> np.ndarray:
    return np.array([4.0 * np.sin(t), 4.0, 4.0])


def reference(k: int) -> np.ndarray:
    return REFERENCES[(k // 100) % len(REFERENCES)]


@dataclass
class QpInstance:
    """What the MPC saw at one step."""

    x: np.ndarray
    d: np.ndarray
    y_ref: np.ndarray
    dm: DiscreteModel
    u: np.ndarray


def plant_step(model: CoaxialAttitudeModel, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
    h = TS / SUBSTEPS
    for j in range(SUBSTEPS):
        x = model.rk4_step(x, u, disturbance(k * TS + j * h), h)
    return x


def run_step_loop(model: CoaxialAttitudeModel, cfg: ControllerConfig, steps: int) -> tuple:
    ctrl = EsoMpcController(model, cfg)
    x = np.zeros(6)
    ctrl.reset(x)
    times = np.zeros(steps)
    cpu = np.zeros(steps)
    us = np.zeros((steps, 3))
    clock, cpu_clock = time.perf_counter, time.thread_time
    for k in range(steps):
        meas = Measurement(x[:3].copy(), x[3:].copy())
        y_ref = reference(k)
        c0 = cpu_clock()
        t0 = clock()
        out = ctrl.step(meas, y_ref)
        times[k] = clock() - t0
        cpu[k] = cpu_clock() - c0
        us[k] = out.u_Nm
        x = plant_step(model, x, out.u_Nm, k)
    return times, us, ctrl.failures, cpu


def run_staged_loop(model: CoaxialAttitudeModel, cfg: ControllerConfig, steps: int) -> tuple:
    """The same closed loop, with EsoMpcController.step()'s stages run one by one and timed."""
    ctrl = EsoMpcController(model, cfg)
    eso, mpc = ctrl.eso, ctrl.mpc
    prob = mpc._primary  # the QP of Problem (10), to time its update and solve apart
    x = np.zeros(6)
    ctrl.reset(x)
    stages = np.zeros((steps, 5))  # eso, linearize, discretize, qp update, qp solve
    iterations = np.zeros(steps, dtype=int)
    us = np.zeros((steps, 3))
    seq: list[QpInstance] = []
    u_prev = np.zeros(3)
    dm_prev: DiscreteModel | None = None
    clock = time.perf_counter
    for k in range(steps):
        y_ref = reference(k)
        angles = x[:3].copy()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # as step()
            t0 = clock()
            est = eso._update(angles, u_prev, dm_prev)
            t1 = clock()
            lin = model.linearize(est.x_hat)
            t2 = clock()
            dm = discretize(lin, TS)
            t3 = clock()
            reason = prob.load(est.x_hat, est.d_hat, y_ref, dm)
            t4 = clock()
            res = prob.solve()
            t5 = clock()
        if reason is not None or not res.ok:
            raise SystemExit(f"step {k}: the QP failed ({reason or res.status}); cannot time it")
        u = np.minimum(np.maximum(res.x[prob.sl_u][:3], -mpc.umax), mpc.umax)
        stages[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
        iterations[k] = res.iterations
        us[k] = u
        seq.append(QpInstance(est.x_hat, est.d_hat, y_ref, dm, u))
        u_prev, dm_prev = u, dm
        x = plant_step(model, x, u, k)
    return stages, us, seq, iterations


# ---------------------------------------------------------------------------------------------
# The comparison: Problem (10) written the usual way, rebuilt every step.


def build_problem10(inst: QpInstance, cfg: MpcConfig) -> tuple:
    """P, q, A, l, u of Problem (10) with full variables [x_0..x_N, u, x^s, u^s, y^s]."""
    N = cfg.horizon
    dm = inst.dm
    Q, R, S = np.diag(cfg.q_diag), np.diag(cfg.r_diag), np.diag(cfg.s_diag)
    nx, nu = 6, 3
    n_x, n_u = nx * (N + 1), nu * N
    Hxx = sp.block_diag([sp.kron(sp.eye(N), Q), sp.csc_matrix((nx, nx))])
    Hxxs = sp.vstack([sp.kron(np.ones((N, 1)), -Q), sp.csc_matrix((nx, nx))])
    Huu = sp.kron(sp.eye(N), R)
    Huus = sp.kron(np.ones((N, 1)), -R)
    H = sp.bmat(
        [
            [Hxx, None, Hxxs, None, None],
            [None, Huu, None, Huus, None],
            [Hxxs.T, None, N * Q, None, None],
            [None, Huus.T, None, N * R, None],
            [None, None, None, None, S],
        ],
        format="csc",
    )
    P = sp.triu(2.0 * H, format="csc")
    q = np.concatenate([np.zeros(n_x + n_u + nx + nu), -2.0 * S @ inst.y_ref])
    w = dm.c + dm.Gd @ inst.d
    # dynamics: -Ad x_k - Bd u_k + x_{k+1} = w
    Ax_dyn = sp.kron(sp.eye(N, N + 1, k=1), sp.eye(nx)) - sp.kron(sp.eye(N, N + 1), dm.Ad)
    Au_dyn = -sp.kron(sp.eye(N), dm.Bd)
    sel_0 = sp.hstack([sp.eye(nx), sp.csc_matrix((nx, nx * N))])
    sel_N = sp.hstack([sp.csc_matrix((nx, nx * N)), sp.eye(nx)])
    A = sp.bmat(
        [
            [sel_0, None, None, None, None],
            [Ax_dyn, Au_dyn, None, None, None],
            [sel_N, None, -sp.eye(nx), None, None],
            [None, None, dm.Ad - np.eye(nx), dm.Bd, None],
            [None, None, -C_OUT, None, sp.eye(3)],
            [None, sp.eye(n_u), None, None, None],
            [None, None, None, sp.eye(nu), None],
        ],
        format="csc",
    )
    umax = np.asarray(cfg.input_limit_Nm)
    margin = cfg.steady_state_margin
    eq = np.concatenate([inst.x, np.tile(w, N), np.zeros(nx), -w, np.zeros(3)])
    lo = np.concatenate([eq, np.tile(-umax, N), -margin * umax])
    up = np.concatenate([eq, np.tile(umax, N), margin * umax])
    return P, q, A, lo, up, n_x  # u_0 starts at n_x


def solve_rebuilt(inst: QpInstance, cfg: ControllerConfig, eps: float | None = None) -> tuple:
    P, q, A, lo, up, iu0 = build_problem10(inst, cfg.mpc)
    solver = osqp.OSQP()
    e = cfg.solver.eps_abs if eps is None else eps
    solver.setup(
        P, q, A, lo, up,
        eps_abs=e, eps_rel=e if eps is not None else cfg.solver.eps_rel,
        max_iter=cfg.solver.max_iter if eps is None else 200000,
        polishing=False, verbose=False,
    )  # fmt: skip
    res = solver.solve(raise_error=False)
    return res.x[iu0 : iu0 + 3], res.info.status_val == osqp.SolverStatus.OSQP_SOLVED


def cvxpy_problem(cfg: ControllerConfig) -> tuple:
    import cvxpy as cp

    m = cfg.mpc
    N = m.horizon
    Q, R, S = np.diag(m.q_diag), np.diag(m.r_diag), np.diag(m.s_diag)
    Ad, Bd = cp.Parameter((6, 6)), cp.Parameter((6, 3))
    w, x_t, y_ref = cp.Parameter(6), cp.Parameter(6), cp.Parameter(3)
    X, U = cp.Variable((N + 1, 6)), cp.Variable((N, 3))
    xs, us, ys = cp.Variable(6), cp.Variable(3), cp.Variable(3)
    umax = np.asarray(m.input_limit_Nm)
    cost = cp.quad_form(ys - y_ref, S)
    cons = [X[0] == x_t, X[N] == xs, xs == Ad @ xs + Bd @ us + w, ys == C_OUT @ xs]
    cons += [cp.abs(us) <= m.steady_state_margin * umax]
    for k in range(N):
        cost += cp.quad_form(X[k] - xs, Q) + cp.quad_form(U[k] - us, R)
        cons += [X[k + 1] == Ad @ X[k] + Bd @ U[k] + w, cp.abs(U[k]) <= umax]
    prob = cp.Problem(cp.Minimize(cost), cons)
    return prob, (Ad, Bd, w, x_t, y_ref), U


def time_cvxpy(seq: list[QpInstance], cfg: ControllerConfig) -> tuple:
    import cvxpy as cp

    prob, (Ad, Bd, w, x_t, y_ref), U = cvxpy_problem(cfg)
    times, err = np.zeros(len(seq)), np.zeros(len(seq))
    # warm_start=False: CVXPY 1.9's warm path updates OSQP's A by value, and the number of
    # entries changes when a parameter entry is exactly zero; osqp 1.x then prints an error,
    # keeps the old matrix and returns a wrong answer (seen here: u0 off by 0.5 N·m).
    kw = dict(
        solver=cp.OSQP, warm_start=False, eps_abs=cfg.solver.eps_abs,
        eps_rel=cfg.solver.eps_rel, max_iter=cfg.solver.max_iter, polishing=False,
    )  # fmt: skip
    for i, inst in enumerate(seq):
        t0 = time.perf_counter()
        Ad.value, Bd.value = inst.dm.Ad, inst.dm.Bd
        w.value = inst.dm.c + inst.dm.Gd @ inst.d
        x_t.value, y_ref.value = inst.x, inst.y_ref
        prob.solve(**kw)
        times[i] = time.perf_counter() - t0
        err[i] = np.max(np.abs(U.value[0] - inst.u))
    return times, err


def pct(a: np.ndarray, p: float) -> float:
    return float(np.percentile(a, p) * 1e6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--cvxpy-steps", type=int, default=1000)
    args = ap.parse_args()
    cfg = ControllerConfig()
    model = CoaxialAttitudeModel.from_rigid_body(RigidBody())
    print(f"machine: {os.cpu_count()} CPUs, {_cpu_model()}, python {platform.python_version()}, "
          f"numpy {np.__version__}, osqp {osqp.__version__}")  # fmt: skip
    with threadpool_limits(limits=1):
        # warm-up (imports, caches), then the two closed loops
        run_step_loop(model, cfg, 200)
        load_before = os.getloadavg()[0]
        step_t, step_u, failures, step_cpu = run_step_loop(model, cfg, args.steps)
        stages, staged_u, seq, iterations = run_staged_loop(model, cfg, args.steps)
        same = float(np.max(np.abs(staged_u - step_u)))
        if same > 1e-12:
            raise SystemExit(f"the staged loop differs from step() by {same:.2e} N·m")
        qp_ours = stages[:, 3] + stages[:, 4]

        rebuild_t, rebuild_err = np.zeros(len(seq)), np.zeros(len(seq))
        for i, inst in enumerate(seq):
            t0 = time.perf_counter()
            u_rb, _ = solve_rebuilt(inst, cfg)
            rebuild_t[i] = time.perf_counter() - t0
            rebuild_err[i] = np.max(np.abs(u_rb - inst.u))
        # CVXPY is optional (not a dependency): without it the comparison is left out.
        has_cvxpy = args.cvxpy_steps > 0 and importlib.util.find_spec("cvxpy") is not None
        if has_cvxpy:
            cvx_t, cvx_err = time_cvxpy(seq[: args.cvxpy_steps], cfg)

        ref_err = np.zeros(len(seq))
        for i, inst in enumerate(seq):
            u_ref, ok = solve_rebuilt(inst, cfg, eps=1e-10)
            if not ok:
                raise SystemExit(f"step {i}: the tight reference did not solve")
            ref_err[i] = np.max(np.abs(inst.u - u_ref))

    names = ["eso update", "linearize", "discretize (ZOH)", "qp update", "qp solve"]
    print(f"closed loop: {args.steps} steps, Ts {TS} s, solver failures {failures}")
    print(f"{'stage':<26}{'p50 µs':>10}{'p99 µs':>10}")
    print(f"{'whole step()':<26}{pct(step_t, 50):>10.1f}{pct(step_t, 99):>10.1f}"
          f"   (load average {load_before:.2f}; {np.mean(step_t > 300e-6) * 100:.1f} % of steps"
          f" over 300 µs)")  # fmt: skip
    print(
        f"{'whole step(), CPU time':<26}{pct(step_cpu, 50):>10.1f}{pct(step_cpu, 99):>10.1f}"
        "   (this thread's CPU time: without the time other processes took the core)"
    )
    for j, name in enumerate(names):
        print(f"{'  ' + name:<26}{pct(stages[:, j], 50):>10.1f}{pct(stages[:, j], 99):>10.1f}")
    print(f"{'  qp update + solve':<26}{pct(qp_ours, 50):>10.1f}{pct(qp_ours, 99):>10.1f}")
    print(f"OSQP iterations: median {np.median(iterations):.0f}, p99 "
          f"{np.percentile(iterations, 99):.0f}, max {iterations.max()} (the first, cold solve: "
          f"{iterations[0]})")  # fmt: skip
    step_other = step_t - np.median(qp_ours)  # the step without its QP stage
    rb_ratio = pct(rebuild_t, 50) / pct(qp_ours, 50)
    rb_step = (np.median(step_other) + np.median(rebuild_t)) / np.median(step_t)
    cvx_ratio = cvx_step = float("nan")
    if has_cvxpy:
        cvx_ratio = pct(cvx_t, 50) / pct(qp_ours, 50)
        cvx_step = (np.median(step_other) + np.median(cvx_t)) / np.median(step_t)
    print(f"{'rebuild OSQP each step':<26}{pct(rebuild_t, 50):>10.1f}{pct(rebuild_t, 99):>10.1f}"
          f"   x{rb_ratio:.1f} of our QP stage, x{rb_step:.1f} of our step "
          f"(its u0 within {rebuild_err.max():.1e} N·m of ours)")  # fmt: skip
    if has_cvxpy:
        print(f"{'CVXPY parameters':<26}{pct(cvx_t, 50):>10.1f}{pct(cvx_t, 99):>10.1f}"
              f"   x{cvx_ratio:.1f} of our QP stage, x{cvx_step:.1f} of our step "
              f"({len(cvx_t)} steps; its u0 within {cvx_err.max():.1e} N·m of ours)")  # fmt: skip
    else:
        print("CVXPY parameters: skipped (cvxpy is not installed, or --cvxpy-steps 0)")
    print(f"first input vs tight reference (eps 1e-10): max {ref_err.max():.2e} N·m, "
          f"p99 {np.percentile(ref_err, 99):.2e} N·m")  # fmt: skip
    result = {
        "step_us_p50": round(pct(step_t, 50), 1),
        "step_us_p99": round(pct(step_t, 99), 1),
        "step_cpu_us_p50": round(pct(step_cpu, 50), 1),
        "step_cpu_us_p99": round(pct(step_cpu, 99), 1),
        "load_average_1min": round(load_before, 2),
        "stages_us_p50": {n: round(pct(stages[:, j], 50), 1) for j, n in enumerate(names)},
        "stages_us_p99": {n: round(pct(stages[:, j], 99), 1) for j, n in enumerate(names)},
        "qp_us_p50": round(pct(qp_ours, 50), 1),
        "osqp_iterations_p50": float(np.median(iterations)),
        "rebuild_ratio": round(rb_ratio, 2),
        "cvxpy_ratio": round(cvx_ratio, 2) if has_cvxpy else None,
        "rebuild_step_ratio": round(float(rb_step), 2),
        "cvxpy_step_ratio": round(float(cvx_step), 2) if has_cvxpy else None,
        "u0_error_max_Nm": float(f"{ref_err.max():.3e}"),
        "steps": args.steps,
        "solver_failures": failures,
    }
    print(json.dumps(result))
    return 0


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


if __name__ == "__main__":
    raise SystemExit(main())
