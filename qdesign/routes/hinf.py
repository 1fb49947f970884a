"""The paper's route: eq. (35) through the pseudo open loop L = P~ K of eq. (36) and hinfsyn.

The generalized plant has exogenous input ``w``, control ``u`` and measurement
``e = w - P~ u``, with outputs ``z1 = W_PD e`` (so ``W_PD S``), ``z2 = W_MD P~ u`` (so
``W_MD T``; the improper W_MD enters only through the proper product ``W_MD P~``) and
``z3 = rho u``. Without ``z3`` the matrix D12 = [0; 0] is rank deficient and hinfsyn
refuses the problem; ``rho`` is a small control weight whose effect vanishes as rho -> 0
(the default sweeps rho down until gamma stops moving, see :func:`design_hinf`).

The problem's own conditions (``||W_T Q|| < 1``, ``|Delta_i Q| < 1`` for each extra plant)
are imposed as further outputs ``c_i X_i P~ u`` (``X_i T`` with ``T = Q``), re-weighted until
they hold; a measured condition, which has no LTI system, is checked and reported.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
import warnings

import numpy as np

from ..certified.result import Design
from ..certified.status import SOLVER_ERROR, UNSTABLE, status_from_certificates
from ..certified.verify import asymptotic_bounds, certify, grid_costs, require_slycot
from ..core.errors import ProblemError, SolverError, SolverTimeout
from ..core.grid import band_rad_s, log_grid, weight_crossover_rad_s
from ..core.heavy import ct, slycot
from ..core.lti import balance, freqresp, is_stable, relative_degree, weighted
from ..core.options import HinfOptions, check_count, check_positive, options_of
from ..core.parallel import signals_held
from ..core.reduce import cancel_pairs, near_cancellations, truncate_fast_modes
from ..core.threads import blas_threads
from ..loop.loopcheck import checks_loop
from .nehari import reference_bound

__all__ = ["default_pseudo_plant", "normalize_pseudo_plant", "generalized_plant",
           "hinfsyn_with_timeout", "suboptimal_hinfsyn", "recover_q", "clean_q", "design_hinf",
           "MAX_ORDER"]

MAX_ORDER = 200
# hinfsyn's controller is taken this far (relative) above its optimal gamma (see
# suboptimal_hinfsyn); [design.hinf] gamma_margin
GAMMA_MARGIN = 1e-4


def default_pseudo_plant(problem) -> ct.TransferFunction:
    """A P~ satisfying Theorem 1 of the paper's ref. [22] when the problem gives none.

    ``P_n`` itself where it is stable and minimum phase (it is minimum phase by validation),
    with poles in the closed right half plane (e.g. the double integrator ``1/(J s^2)``)
    moved to ``-max(|p|, omega_lo)``, ``omega_lo`` being the bottom of the problem's band;
    extra first-order poles at the top of the band raise its relative degree to the excess
    of W_MD where that is larger.
    """
    P = problem.plant
    z = np.atleast_1d(ct.zeros(P))
    p = np.atleast_1d(ct.poles(P)).astype(complex)
    lo, hi = band_rad_s(problem, margin_decades=0.0)
    moved = np.array([r if r.real < 0 else complex(-max(abs(r), lo / 10.0), 0.0) for r in p])
    extra = problem.q_relative_degree - (moved.size - z.size)
    if extra > 0:
        moved = np.concatenate([moved, np.full(extra, -10.0 * hi)])
    num = np.real(np.poly(z)) if z.size else np.array([1.0])
    den = np.real(np.poly(moved))
    # unit DC gain: only the shape of P~ matters to eq. (36)
    return ct.tf(num * den[-1] / num[-1], den)


def normalize_pseudo_plant(problem, P_tilde) -> ct.TransferFunction:
    """Scale P~ to unit gain where ``|W_PD| = |W_MD|`` (else at the band's geometric mean).

    By Theorem 1 of the paper's ref. [22], L = P~K does not depend on P~, a constant factor
    included; but the control weight ``rho u`` does, through the size of K. With
    ``|P~| = 1`` where Q rolls off, K is of order one there and one rho sweep fits plants of
    any gain (a double integrator 1/(J s^2) needs rho 1e5 times smaller unscaled).
    """
    w_m = weight_crossover_rad_s(problem)
    g = abs(complex(freqresp(P_tilde, np.array([w_m]))[0]))
    return ct.tf(P_tilde) * (1.0 / g)


def generalized_plant(P_tilde, W_PD, W_MD, rho: float, extra=()) -> ct.StateSpace:  # noqa: N803
    """Generalized plant of eq. (36): inputs ``[w, u]``, outputs ``[z1, z2, z3, (z4...), e]``.

    Parameters
    ----------
    P_tilde : LTI system
        Pseudo plant P~ of eq. (26).
    W_PD, W_MD : control.TransferFunction
        Weights of eq. (35); ``W_MD`` may be improper when P~ has enough relative degree.
    rho : float
        Control weight making D12 = [0; 0; rho] full rank.
    extra : sequence of (control.TransferFunction, float)
        Further weights ``X_i`` on ``T = Q`` with their scales ``c_i``: outputs
        ``c_i X_i P~ u`` (the problem's conditions).

    Returns
    -------
    control.StateSpace
        Closing ``u = K e`` gives ``[W_PD S; W_MD T; rho K S; c_i X_i T]`` with
        ``S = 1/(1 + P~K)``.
    """
    if not (rho > 0 and np.isfinite(rho)):
        raise ProblemError(f"rho must be positive and finite, got {rho}")
    G2 = weighted(W_MD, P_tilde, keep_input=True)  # [P~ u; W_MD P~ u], shared states
    A2, B2 = G2.A, G2.B
    Cy, Cz2 = G2.C[:1], G2.C[1:]
    Dy, Dz2 = G2.D[:1], G2.D[1:]
    W1 = ct.ss(W_PD)
    Aw, Bw, Cw, Dw = W1.A, W1.B, W1.C, W1.D
    n2, nw = A2.shape[0], Aw.shape[0]
    A = np.block([[A2, np.zeros((n2, nw))], [-Bw @ Cy, Aw]])
    B = np.block([[np.zeros((n2, 1)), B2], [Bw, -Bw @ Dy]])
    C = np.block([[-Dw @ Cy, Cw], [Cz2, np.zeros((1, nw))], [np.zeros((1, n2 + nw))]])
    rho_m = np.full((1, 1), float(rho))
    D = np.block([[Dw, -Dw @ Dy], [np.zeros((1, 1)), Dz2], [np.zeros((1, 1)), rho_m]])
    names = ["z1", "z2", "z3"]
    for i, (X, scale) in enumerate(extra):
        Gx = weighted(X, P_tilde) * float(scale)  # its own copy of P~'s states, driven by u
        nx, n = Gx.nstates, A.shape[0]
        A = np.block([[A, np.zeros((n, nx))], [np.zeros((nx, n)), Gx.A]])
        B = np.vstack([B, np.hstack([np.zeros((nx, 1)), Gx.B])])
        C = np.hstack([C, np.zeros((C.shape[0], nx))])
        C = np.vstack([C, np.hstack([np.zeros((1, n)), Gx.C])])
        D = np.vstack([D, np.hstack([np.zeros((1, 1)), Gx.D])])
        names.append(f"z{4 + i}")
    n = A.shape[0]
    C = np.vstack([C, np.hstack([-Cy, np.zeros((1, n - n2))])])
    D = np.vstack([D, np.hstack([np.ones((1, 1)), -Dy])])
    return ct.ss(A, B, C, D, inputs=["w", "u"], outputs=[*names, "e"])


def suboptimal_hinfsyn(P, gamma_margin: float = GAMMA_MARGIN):
    """Hinfsyn's optimal gamma, then its central controller at ``(1 + gamma_margin)`` times it.

    python-control's ``hinfsyn`` returns the controller at the end of slycot sb10ad's gamma
    bisection, at the edge of the admissible set: there the Riccati solutions are singular
    (rcond 1e-14 on the paper's problem) and the controller's last digits, hence the Q
    recovered from it and its near pole-zero cancellations, depend on the BLAS and the CPU
    (order 2 on one machine, order 4 and +0.05% on another). The central controller at a
    gamma a stated margin above the optimum (sb10ad ``job=4``) is well conditioned and the
    same on every machine to the digits reported; its cost is at most the margin above the
    optimum of the regularised problem.

    Returns
    -------
    (control.StateSpace, float, list[float], float)
        K, the gamma it was computed at, its four condition estimates, the optimal gamma.
    """
    A, B, C, D = (np.asarray(M, float) for M in (P.A, P.B, P.C, P.D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    g_opt = float(slycot.sb10ad(n, m, p, 1, 1, 1e100, A, B, C, D, job=3)[0])
    margin = gamma_margin
    while True:
        # sb10ad's estimate of the optimum is itself within its own tolerance: where no
        # stabilising controller exists at the margin, the margin grows tenfold (to 10%)
        try:
            out = slycot.sb10ad(n, m, p, 1, 1, g_opt * (1.0 + margin), A, B, C, D, job=4)
            break
        except slycot.exceptions.SlycotError:
            if margin >= 0.1:
                raise
            margin *= 10.0
    K = ct.ss(*out[1:5])
    return K, float(out[0]), [float(r) for r in out[9]], g_opt


def _hinfsyn_child(conn, mats, gamma_margin) -> None:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGTERM, signal.SIGHUP))
    try:
        K, gamma, rcond, g_opt = suboptimal_hinfsyn(ct.ss(*mats), gamma_margin)
        conn.send(("ok", (K.A, K.B, K.C, K.D), gamma, (rcond, g_opt)))
    except Exception as exc:  # report whatever slycot raised, as text
        conn.send(("error", f"{type(exc).__name__}: {' '.join(str(exc).split())}", None, None))
    finally:
        conn.close()


def hinfsyn_with_timeout(P: ct.StateSpace, timeout_s: float = 60.0,
                         gamma_margin: float = GAMMA_MARGIN):
    """Run :func:`suboptimal_hinfsyn` in a child process so that a hang becomes an error.

    Returns
    -------
    (control.StateSpace, float, list[float], float)
        Controller K, the gamma it was computed at, its four condition estimates (rcond) and
        hinfsyn's optimal gamma.

    Raises
    ------
    SolverTimeout
        If sb10ad has not returned after ``timeout_s`` seconds (the child is killed).
    SolverError
        If hinfsyn raises (e.g. the problem violates its assumptions).
    """
    require_slycot()
    if mp.current_process().daemon:
        return _hinfsyn_in_thread(P, timeout_s, gamma_margin)
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_hinfsyn_child, args=(child, (P.A, P.B, P.C, P.D), gamma_margin),
                       daemon=True)
    try:
        with signals_held():  # a SIGTERM during the fork is delivered after it, not lost
            proc.start()
        child.close()
        if not parent.poll(timeout_s):
            raise SolverTimeout(f"hinfsyn (slycot sb10ad) did not return within {timeout_s:g} s")
        status, payload, gamma, extra = parent.recv()
    except EOFError:
        raise SolverError("hinfsyn's worker process died without an answer") from None
    finally:
        if proc.pid is not None:
            if proc.is_alive():
                proc.kill()
            proc.join(1.0)
        parent.close()
    if status != "ok":
        raise SolverError(f"hinfsyn failed: {payload}")
    rcond, g_opt = extra
    return ct.ss(*payload), gamma, rcond, g_opt


def _hinfsyn_in_thread(P, timeout_s, gamma_margin):
    """Fallback inside daemonic workers (joblib/dask), which may not start processes.

    A hang still becomes :class:`SolverTimeout`, but the thread cannot be killed and is left
    to finish in the background.
    """
    box = {}

    def work():
        try:
            box["ok"] = suboptimal_hinfsyn(P, gamma_margin)
        except Exception as exc:  # noqa: BLE001 - reported as SolverError below
            box["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"

    t = threading.Thread(target=work, daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise SolverTimeout(f"hinfsyn (slycot sb10ad) did not return within {timeout_s:g} s")
    if "error" in box:
        raise SolverError(f"hinfsyn failed: {box['error']}")
    return box["ok"]


def recover_q(K, P_tilde) -> ct.StateSpace:
    """``Q = P~K / (1 + P~K)`` in state space, with the controller's realisation balanced first.

    Near the singular limit (rho -> 0) hinfsyn returns K with entries of 1e14; the closed
    loop formed from it directly has eigenvalues in the wrong half plane although hinfsyn's
    own closed loop is stable. A balanced realisation (slycot ab09ad, when K is stable) or
    a diagonal scaling (otherwise) restores them.
    """
    K = balance(K)
    if K.nstates and is_stable(K):

        try:
            with warnings.catch_warnings():
                # slycot warns when K is not minimal and drops the states that do not count
                # (the same transfer function; the Q formed from it is certified afresh)
                warnings.simplefilter("ignore")
                K = ct.balred(K, K.nstates)  # balanced realisation
        except Exception:  # noqa: BLE001 - keep the diagonally scaled K
            pass
    L = ct.series(K, ct.ss(P_tilde))
    return balance(ct.feedback(L, 1))


def _dense_cost(problem, opt):
    """``cost(Q)``: the eq. (35) peak on a dense grid of the band (to judge simplifications)."""
    lo, hi = band_rad_s(problem)
    omega = log_grid(lo, hi * opt.fast_factor, 4000)
    return lambda q: float(np.max(grid_costs(problem, q, omega, keys=("eq35",))["eq35"])), hi


def clean_q(problem, Q_full, opt: HinfOptions | None = None) -> tuple[ct.StateSpace, dict]:
    """Minimal, artefact-free Q from the recovered one, each step accepted only if harmless.

    Each step is verified on a dense grid of the problem's band (the eq. (35) cost may rise by
    at most ``minimal_rtol``, else the step is undone): pole-zero pairs that cancel (the
    poles of P~ that K cancels) are removed one by one, closest first, and poles beyond
    ``fast_factor`` times the top of the band are dropped with the DC gain kept (the rho -> 0
    artefacts, a pole near -1e11 as rho shrinks, that also make slycot's norm unreliable),
    then the fastest remaining poles one by one while the cost allows. Pairs that remain
    within 1% are reported.
    """
    opt = opt or problem.options.hinf
    cost, hi = _dense_cost(problem, opt)
    ref = cost(Q_full)
    steps = {}
    # one-sided: a removal that lowers the cost is kept (what is returned is certified
    # afresh); a two-sided test rejected a pair at 3e-4 whose removal gained 5e-4, on one
    # machine and not on another, by where rounding fell
    Q, removed = cancel_pairs(Q_full, lambda q: is_stable(q) and
                              cost(q) <= (1.0 + opt.minimal_rtol) * ref)
    if removed:
        steps["pole_zero_cancellation"] = (f"order {Q_full.nstates} -> {Q.nstates}: "
                                           f"{removed} pair(s) removed")
    try:
        cand = truncate_fast_modes(Q, None, problem.q_relative_degree,
                                   omega_max=hi * opt.fast_factor)
    except Exception as exc:  # noqa: BLE001 - a failed simplification is skipped, not fatal
        steps["fast_modes_dropped"] = f"skipped: {exc}"
    else:
        if cand.nstates < Q.nstates:
            val = cost(cand)
            if is_stable(cand) and val <= (1.0 + opt.minimal_rtol) * ref:
                steps["fast_modes_dropped"] = (f"order {Q.nstates} -> {cand.nstates}, cost "
                                               f"change {val / ref - 1:+.2e}")
                Q = cand
            else:
                steps["fast_modes_dropped"] = f"rejected: cost change {val / ref - 1:+.2e}"
    # then the fastest remaining pole, one at a time, while the cost allows it: hinfsyn's
    # poles decades above the band (5e5 rad/s on the paper's problem at rho = 1e-3) are
    # invisible to the cost and make the sampled filters ill-conditioned
    dropped = []
    while Q.nstates > problem.q_relative_degree:
        cand = truncate_fast_modes(Q, Q.nstates - 1, problem.q_relative_degree)
        if cand.nstates >= Q.nstates or not is_stable(cand):
            break
        val = cost(cand)
        if val > (1.0 + opt.minimal_rtol) * ref:
            break
        dropped.append(f"order {Q.nstates} -> {cand.nstates}, cost change {val / ref - 1:+.2e}")
        Q = cand
    if dropped:
        steps["slow_order_reduction"] = dropped
    left = near_cancellations(Q)
    if left:
        steps["near_cancellations_kept"] = left
    return Q, steps


def _design_once(problem, P_tilde, rho, opt, extra=()):
    P = generalized_plant(P_tilde, problem.W_PD, problem.W_MD, rho, extra)
    K, gamma, rcond, g_opt = hinfsyn_with_timeout(P, opt.timeout_s, opt.gamma_margin)
    Q_full = recover_q(K, P_tilde)
    more = {"gamma_optimal_estimate": g_opt}
    if not is_stable(Q_full):
        return K, gamma, rcond, Q_full, None, more
    Q, steps = clean_q(problem, Q_full, opt)
    v = certify(problem, Q, ["eq35"])["eq35"].norm
    return K, gamma, rcond, Q, v, {**more, "full_order": int(Q_full.nstates),
                                   "simplification": steps}


def _rho_sweep(problem, P_tilde, rhos, opt, extra=()):
    """Sweep rho down; ``(best, sweep, converged, last_error)``."""
    sweep, best, last_error = [], None, None
    converged = len(rhos) == 1
    prev_gamma = None
    for r in rhos:
        try:
            K, gamma, rcond, Q, v, more = _design_once(problem, P_tilde, r, opt, extra)
        except SolverTimeout:
            raise
        except SolverError as exc:
            last_error = str(exc)
            sweep.append({"rho": r, "gamma": None, "verified_gamma": None, "error": str(exc)})
            break
        sweep.append({"rho": r, "gamma": gamma, "verified_gamma": v, "rcond": rcond})
        if v is not None and (best is None or v < best["v"]):
            best = {"rho": r, "K": K, "gamma": gamma, "rcond": rcond, "v": v, "Q": Q, **more}
        if v is None and best is not None:
            break  # numerical breakdown: smaller rho only gets worse
        if prev_gamma is not None and abs(prev_gamma - gamma) <= opt.rho_converged_rtol * gamma:
            converged = True
            break
        prev_gamma = gamma
    return best, sweep, converged, last_error


def _condition_weights(problem):
    """The problem's LTI conditions ``(key, X)`` with ``X Q`` the cost: W_T and each plant."""
    out = []
    if "W_T" in problem.weights:
        out.append(("rs:W_T", problem.weights["W_T"]))
    out += [(f"rs:{name}", Delta) for name, _, Delta in problem.plants]
    return out


def _impose_conditions(problem, P_tilde, best, opt, info):
    """Impose the conditions as extra outputs ``t X_i P~ u`` with the smallest ``t`` that works.

    The stacked norm of eq. (36) with the extra outputs bounds the sum of squares, so a
    design with ``||[...; t X_i T]|| <= gamma`` has ``||X_i Q|| <= gamma / t``: ``t`` is
    doubled until every condition holds, then bisected down (``condition_rounds`` steps) to
    the smallest ``t`` found that holds them, which costs eq. (35) least.
    """
    conds = _condition_weights(problem)
    if not conds:
        return best
    keys = [k for k, _ in conds]

    def holds(design):
        vals = certify(problem, design["Q"], keys)
        return all(vals[k].norm is not None and vals[k].norm <= 1.0 for k in keys), \
            {k: vals[k].norm for k in keys}

    ok, vals = holds(best)
    if ok:
        return best
    rounds = []

    def attempt(t):
        cand, _, _, err = _rho_sweep(problem, P_tilde, (best["rho"],), opt,
                                     [(X, t) for _, X in conds])
        if cand is None:
            rounds.append({"t": t, "error": err or "unstable Q"})
            return None, False
        good, v = holds(cand)
        rounds.append({"t": t, "values": v, "verified_gamma": cand["v"], "holds": good})
        return cand, good

    t_lo, t_hi, feasible = 0.0, best["gamma"] * max(v for v in vals.values() if v), None
    for _ in range(12):  # double until the conditions hold
        cand, good = attempt(t_hi)
        if good:
            feasible = cand
            break
        t_lo, t_hi = t_hi, 2.0 * t_hi
    if feasible is not None:
        for _ in range(opt.condition_rounds):  # then the smallest t that still holds them
            t = 0.5 * (t_lo + t_hi)
            cand, good = attempt(t)
            if good:
                t_hi, feasible = t, cand if cand["v"] <= feasible["v"] else feasible
            else:
                t_lo = t
    info["condition_rounds"] = rounds
    if feasible is None:
        return best
    info["notes"].append("the problem's conditions are imposed as extra outputs of eq. (36) "
                         f"weighted by t = {t_hi:.4g} (the stacked norm bounds the sum of "
                         "squares, so the design is conservative: --method socp imposes them "
                         "exactly)")
    return feasible


def _reduce(problem, Q, order, info):
    """Q with at most ``order`` states (fast modes dropped, DC gain and relative degree kept).

    Raises
    ------
    SolverError
        If no stable Q of that order comes out (the reason is in the message).
    """
    info["unreduced_verified_gamma"] = certify(problem, Q, ["eq35"])["eq35"].norm
    info["unreduced_order"] = int(Q.nstates)
    Qr = truncate_fast_modes(Q, order, problem.q_relative_degree)
    if Qr.nstates > order:  # pragma: no cover - truncate_fast_modes guarantees it
        raise SolverError(f"reduction to order {order} left {Qr.nstates} states")
    if not is_stable(Qr):
        raise SolverError(f"the order-{order} reduction of the hinf Q is unstable")
    info["reduced_to_order"] = order
    return Qr


def _check_args(problem, rho, order, opt):
    if rho is not None:
        check_positive(rho, "rho", upper=1e6)
    if order is not None:
        order = check_count(order, "order", upper=MAX_ORDER)
        if order < problem.q_relative_degree:
            raise ProblemError(f"order {order} is below the plant's relative degree "
                               f"{problem.q_relative_degree}: Q P_n^-1 would be improper")
    return order


@checks_loop
def design_hinf(problem, *, rho: float | None = None, order: int | None = None,
                timeout_s: float | None = None, options: HinfOptions | None = None) -> Design:
    """Design Q by the paper's route: hinfsyn on eq. (36), then ``Q = L / (1 + L)``.

    Parameters
    ----------
    problem : Problem
        Needs ``W_PD`` and ``W_MD``; uses ``pseudo_plant`` or :func:`default_pseudo_plant`.
    rho : float, optional
        Control weight of the regularised problem. Default: sweep ``options.rho_sweep`` down
        until hinfsyn's gamma changes by less than ``rho_converged_rtol`` per step, and keep
        the step whose recovered Q has the smallest certified cost.
    order : int, optional
        Return a Q of at most this order (fast modes dropped, DC gain and relative degree
        kept; see :func:`qdesign.core.reduce.truncate_fast_modes`), certified afresh; fails with
        the reason when no stable one comes out.
    timeout_s : float, optional
        Time limit of each hinfsyn call (overrides ``options.timeout_s``).
    options : HinfOptions, optional
        Default: the problem's ``[design.hinf]``.

    Returns
    -------
    Design
        ``gamma`` is hinfsyn's; ``verified_gamma`` and ``constraints`` are the certified norms
        of the returned Q's costs; ``info`` holds rho, rcond, the sweep and the pseudo plant.
        ``optimal`` only when the sweep converged, every cost is certified and every
        condition of the problem holds.

    Raises
    ------
    SolverTimeout
        When hinfsyn hangs.
    ProblemError
        On a bad argument.

    Notes
    -----
    Eq. (36) with ``L = P~K``: ``W_PD S = W_PD (1 - Q)`` and ``W_MD T = W_MD Q``, so the
    cost is eq. (35). Q has the relative degree of ``P~ K``, at least that of P~, which the
    problem validation makes at least that of ``P_n``.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> d = design_hinf(load_problem("paper"))
    >>> d.stable, round(d.verified_gamma, 2), d.status
    (True, 5.05, 'optimal')
    """
    opt = options_of(options, HinfOptions, problem.options.hinf).with_(timeout_s=timeout_s)
    order = _check_args(problem, rho, order, opt)
    require_slycot()
    with blas_threads():
        return _design_hinf(problem, rho, order, opt)


def _design_hinf(problem, rho, order, opt) -> Design:
    t0 = time.perf_counter()
    P_tilde = problem.pseudo_plant if problem.pseudo_plant is not None \
        else default_pseudo_plant(problem)
    P_tilde = normalize_pseudo_plant(problem, P_tilde)
    lb = asymptotic_bounds(problem)

    bound, bound_info = reference_bound(problem, ["eq35"], ())
    best, sweep, converged, last_error = _rho_sweep(
        problem, P_tilde, (rho,) if rho is not None else opt.rho_sweep, opt)
    tf = ct.tf(P_tilde)
    info = {"sweep": sweep, "pseudo_plant": {"num": np.squeeze(tf.num[0][0]).tolist(),
                                             "den": np.squeeze(tf.den[0][0]).tolist()},
            "pseudo_plant_default": problem.pseudo_plant is None,
            "gamma_asymptote": lb, "notes": list(lb["notes"]), "options": opt.to_dict(),
            **bound_info}

    def failed(status, error, gamma=None):
        info["error"] = error
        return Design(problem.name, "hinf", status, None, gamma, None, bound,
                      solve_time_s=time.perf_counter() - t0, info=info,
                      problem_data=problem.data)

    if best is None:
        return failed(SOLVER_ERROR, last_error or "no rho gave a stable recovered Q")
    gammas = [s["gamma"] for s in sweep if s.get("gamma") is not None]
    info.update({"rho": best["rho"], "rcond": best["rcond"], "K_order": int(best["K"].nstates),
                 "gamma_rho_limit_estimate": min(gammas),
                 "gamma_over_limit": best["gamma"] / min(gammas) - 1.0,
                 "rho_converged": converged, "full_order": best.get("full_order"),
                 "simplification": best.get("simplification")})
    best = _impose_conditions(problem, P_tilde, best, opt, info)
    Q = best["Q"]
    if order is not None and Q.nstates > order:
        try:
            Q = _reduce(problem, Q, order, info)
        except SolverError as exc:
            return failed(UNSTABLE, str(exc), best["gamma"])
    certs = certify(problem, Q)
    if not all(c.stable for c in certs.values()):
        return failed(UNSTABLE, "the returned Q is unstable", best["gamma"])
    info["certificates"] = {k: c.to_dict() for k, c in certs.items()}
    info["notes"] += [f"{k}: {c.note}" for k, c in certs.items() if c.note]
    status = status_from_certificates(problem, certs, converged, info)
    return Design(
        problem=problem.name, method="hinf", status=status, Q=Q, gamma=best["gamma"],
        verified_gamma=certs["eq35"].norm, gamma_lower_bound=bound,
        constraints={k: c.norm for k, c in certs.items()}, stable=True,
        relative_degree=relative_degree(Q), solve_time_s=time.perf_counter() - t0, info=info,
        certified=all(c.certified for c in certs.values()), problem_data=problem.data,
    )
