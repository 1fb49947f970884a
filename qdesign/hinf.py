"""The paper's route: eq. (35) through the pseudo open loop L = P~ K of eq. (36) and hinfsyn.

The generalized plant has exogenous input ``w``, control ``u`` and measurement
``e = w - P~ u``, with outputs ``z1 = W_PD e`` (so ``W_PD S``), ``z2 = W_MD P~ u`` (so
``W_MD T``; the improper W_MD enters only through the proper product ``W_MD P~``) and
``z3 = rho u``. Without ``z3`` the matrix D12 = [0; 0] is rank deficient and hinfsyn
refuses the problem; ``rho`` is a small control weight whose effect vanishes as rho -> 0
(the default sweeps rho down until gamma stops moving, see :func:`design_hinf`).
"""

from __future__ import annotations

import multiprocessing as mp
import time

import control as ct
import numpy as np

from .errors import ProblemError, SolverError, SolverTimeout
from .lti import balance, is_stable, relative_degree, weighted
from .reduce import cancel_pole_zero, truncate_fast_modes
from .result import OPTIMAL, SOLVER_ERROR, Design
from .verify import certify, gamma_lower_bound, require_slycot

__all__ = ["default_pseudo_plant", "normalize_pseudo_plant", "generalized_plant",
           "hinfsyn_with_timeout", "recover_q",
           "design_hinf", "RHO_SWEEP", "HINFSYN_TIMEOUT_S"]

# rho values tried by default, largest first; the sweep stops once gamma has converged.
RHO_SWEEP = tuple(10.0 ** -k for k in range(1, 8))
# Relative change of hinfsyn's gamma between two sweep steps that counts as converged
# (gamma shrinks about tenfold less per decade of rho, so the remaining gap is ~1/9 of this).
RHO_CONVERGED = 1e-3
# A pole-zero cancellation is accepted when it moves the certified cost by at most this.
MINIMAL_RTOL = 2e-4
# Poles beyond this factor times the top of the problem's band are rho -> 0 artefacts.
FAST_FACTOR = 1e3
# sb10ad can hang on bad data; past this it is killed and SolverTimeout raised.
HINFSYN_TIMEOUT_S = 60.0


def default_pseudo_plant(problem) -> ct.TransferFunction:
    """A P~ satisfying Theorem 1 of the paper's ref. [22] when the problem gives none.

    ``P_n`` itself where it is stable and minimum phase (it is minimum phase by validation),
    with poles in the closed right half plane (e.g. the double integrator ``1/(J s^2)``)
    moved to ``-max(|p|, omega_lo)``, ``omega_lo`` being the bottom of the problem's band;
    extra first-order poles at the top of the band raise its relative degree to the excess
    of W_MD where that is larger.
    """
    from .grid import band_rad_s

    P = problem.plant
    z = np.atleast_1d(ct.zeros(P))
    p = np.atleast_1d(ct.poles(P)).astype(complex)
    lo, hi = band_rad_s(problem, margin_decades=0.0)
    moved = np.array([r if r.real < 0 else complex(-max(abs(r), lo / 10.0), 0.0) for r in p])
    r_needed = max(relative_degree(P), -relative_degree(problem.W_MD), 1)
    extra = r_needed - (moved.size - z.size)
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
    from .grid import weight_crossover_rad_s
    from .lti import freqresp

    w_m = weight_crossover_rad_s(problem)
    g = abs(complex(freqresp(P_tilde, np.array([w_m]))[0]))
    return ct.tf(P_tilde) * (1.0 / g)


def generalized_plant(P_tilde, W_PD, W_MD, rho: float) -> ct.StateSpace:  # noqa: N803
    """Generalized plant of eq. (36): inputs ``[w, u]``, outputs ``[z1, z2, z3, e]``.

    Parameters
    ----------
    P_tilde : LTI system
        Pseudo plant P~ of eq. (26).
    W_PD, W_MD : control.TransferFunction
        Weights of eq. (35); ``W_MD`` may be improper when P~ has enough relative degree.
    rho : float
        Control weight making D12 = [0; 0; rho] full rank.

    Returns
    -------
    control.StateSpace
        Closing ``u = K e`` gives ``[W_PD S; W_MD T; rho K S]`` with ``S = 1/(1 + P~K)``.
    """
    if not rho > 0:
        raise ProblemError(f"rho must be positive, got {rho}")
    G2 = weighted(W_MD, P_tilde, keep_input=True)  # [P~ u; W_MD P~ u], shared states
    A2, B2 = G2.A, G2.B
    Cy, Cz2 = G2.C[:1], G2.C[1:]
    Dy, Dz2 = G2.D[:1], G2.D[1:]
    W1 = ct.ss(W_PD)
    Aw, Bw, Cw, Dw = W1.A, W1.B, W1.C, W1.D
    n2, nw = A2.shape[0], Aw.shape[0]
    A = np.block([[A2, np.zeros((n2, nw))], [-Bw @ Cy, Aw]])
    B = np.block([[np.zeros((n2, 1)), B2], [Bw, -Bw @ Dy]])
    C = np.block([[-Dw @ Cy, Cw], [Cz2, np.zeros((1, nw))], [np.zeros((1, n2 + nw))],
                  [-Cy, np.zeros((1, nw))]])
    rho_m = np.full((1, 1), float(rho))
    D = np.block([[Dw, -Dw @ Dy], [np.zeros((1, 1)), Dz2], [np.zeros((1, 1)), rho_m],
                  [np.ones((1, 1)), -Dy]])
    return ct.ss(A, B, C, D, inputs=["w", "u"], outputs=["z1", "z2", "z3", "e"])


def _hinfsyn_child(conn, mats) -> None:
    try:
        P = ct.ss(*mats)
        K, _, gamma, rcond = ct.hinfsyn(P, 1, 1)
        conn.send(("ok", (K.A, K.B, K.C, K.D), float(gamma), [float(r) for r in rcond]))
    except Exception as exc:  # report whatever slycot raised, as text
        conn.send(("error", f"{type(exc).__name__}: {exc}", None, None))
    finally:
        conn.close()


def hinfsyn_with_timeout(P: ct.StateSpace, timeout_s: float = HINFSYN_TIMEOUT_S):
    """Run ``control.hinfsyn(P, 1, 1)`` in a child process so that a hang becomes an error.

    Returns
    -------
    (control.StateSpace, float, list[float])
        Controller K, hinfsyn's gamma and its four condition estimates (rcond).

    Raises
    ------
    SolverTimeout
        If sb10ad has not returned after ``timeout_s`` seconds (the child is killed).
    SolverError
        If hinfsyn raises (e.g. the problem violates its assumptions).
    """
    require_slycot()
    if mp.current_process().daemon:
        return _hinfsyn_in_thread(P, timeout_s)
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_hinfsyn_child, args=(child, (P.A, P.B, P.C, P.D)), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout_s):
            raise SolverTimeout(f"hinfsyn (slycot sb10ad) did not return within {timeout_s:g} s")
        status, payload, gamma, rcond = parent.recv()
    except EOFError:
        raise SolverError("hinfsyn's worker process died without an answer") from None
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(1.0)
        parent.close()
    if status != "ok":
        raise SolverError(f"hinfsyn failed: {payload}")
    return ct.ss(*payload), gamma, rcond


def _hinfsyn_in_thread(P, timeout_s):
    """Fallback inside daemonic workers (joblib/dask), which may not start processes.

    A hang still becomes :class:`SolverTimeout`, but the thread cannot be killed and is left
    to finish in the background.
    """
    import threading

    box = {}

    def work():
        try:
            K, _, gamma, rcond = ct.hinfsyn(P, 1, 1)
            box["ok"] = (K, float(gamma), [float(r) for r in rcond])
        except Exception as exc:  # noqa: BLE001 - reported as SolverError below
            box["error"] = f"{type(exc).__name__}: {exc}"

    t = threading.Thread(target=work, daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise SolverTimeout(f"hinfsyn (slycot sb10ad) did not return within {timeout_s:g} s")
    if "error" in box:
        raise SolverError(f"hinfsyn failed: {box['error']}")
    K, gamma, rcond = box["ok"]
    return ct.ss(K.A, K.B, K.C, K.D), gamma, rcond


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
            K = ct.balred(K, K.nstates)  # balanced realisation, no state removed
        except Exception:  # noqa: BLE001 - keep the diagonally scaled K
            pass
    L = ct.series(K, ct.ss(P_tilde))
    return balance(ct.feedback(L, 1))


def clean_q(problem, Q_full) -> tuple[ct.StateSpace, dict]:
    """Minimal, artefact-free Q from the recovered one, accepted only if the cost is unchanged.

    Two steps, each verified on a dense grid of the problem's band (the cost may move by at
    most :data:`MINIMAL_RTOL`, else the step is undone): pole-zero pairs that coincide
    (the poles of P~ that K cancels) are removed, and poles beyond :data:`FAST_FACTOR` times
    the top of the band are dropped with the DC gain kept. The latter are the rho -> 0
    artefacts (a pole near -1e11 as rho shrinks) that also make slycot's norm unreliable.
    """
    from .grid import band_rad_s, log_grid
    from .verify import grid_costs

    lo, hi = band_rad_s(problem)
    omega = log_grid(lo, hi * FAST_FACTOR, 4000)
    ref = float(np.max(grid_costs(problem, Q_full, omega)["eq35"]))
    steps = {}
    Q = Q_full
    for name, make in (
        ("pole_zero_cancellation", lambda q: cancel_pole_zero(q)),
        ("fast_modes_dropped", lambda q: truncate_fast_modes(
            q, None, problem.relative_degree, omega_max=hi * FAST_FACTOR)),
    ):
        try:
            cand = make(Q)
        except Exception as exc:  # noqa: BLE001 - a failed simplification is skipped, not fatal
            steps[name] = f"skipped: {exc}"
            continue
        if cand.nstates == Q.nstates:
            continue
        val = float(np.max(grid_costs(problem, cand, omega)["eq35"]))
        if is_stable(cand) and abs(val - ref) <= MINIMAL_RTOL * ref:
            steps[name] = f"order {Q.nstates} -> {cand.nstates}, cost change {val / ref - 1:+.2e}"
            Q = cand
        else:
            steps[name] = f"rejected: cost change {val / ref - 1:+.2e}"
    return Q, steps


def _design_once(problem, P_tilde, rho, timeout_s):
    P = generalized_plant(P_tilde, problem.W_PD, problem.W_MD, rho)
    K, gamma, rcond = hinfsyn_with_timeout(P, timeout_s)
    Q_full = recover_q(K, P_tilde)
    if not is_stable(Q_full):
        return K, gamma, rcond, Q_full, None, {}
    Q, steps = clean_q(problem, Q_full)
    return K, gamma, rcond, Q, certify(problem, Q, ["eq35"])["eq35"].norm, \
        {"full_order": int(Q_full.nstates), "simplification": steps}


def design_hinf(problem, *, rho: float | None = None, order: int | None = None,
                timeout_s: float = HINFSYN_TIMEOUT_S) -> Design:
    """Design Q by the paper's route: hinfsyn on eq. (36), then ``Q = L / (1 + L)``.

    Parameters
    ----------
    problem : Problem
        Needs ``W_PD`` and ``W_MD``; uses ``pseudo_plant`` or :func:`default_pseudo_plant`.
    rho : float, optional
        Control weight of the regularised problem. Default: sweep :data:`RHO_SWEEP` down until
        hinfsyn's gamma changes by less than 0.1% per decade (so it is within ~0.01% of its
        rho -> 0 limit), and keep the step whose recovered Q has the smallest certified cost.
    order : int, optional
        Reduce Q to at most this order (fast modes dropped, DC gain and relative degree kept;
        see :func:`qdesign.reduce.truncate_fast_modes`) and certify the reduced Q.
    timeout_s : float
        Time limit of each hinfsyn call.

    Returns
    -------
    Design
        ``gamma`` is hinfsyn's; ``verified_gamma`` and ``constraints`` are the exact norms of
        the returned Q's costs; ``info`` holds rho, rcond, the sweep and the pseudo plant.

    Raises
    ------
    SolverTimeout, SolverError
        When hinfsyn hangs or fails at every rho.

    Notes
    -----
    Eq. (36) with ``L = P~K``: ``W_PD S = W_PD (1 - Q)`` and ``W_MD T = W_MD Q``, so the
    cost is eq. (35). Q has the relative degree of ``P~ K``, at least that of P~, which the
    problem validation makes at least that of ``P_n``.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> d = design_hinf(load_problem("paper"))
    >>> d.stable, round(d.verified_gamma, 2)
    (True, 5.05)
    """
    t0 = time.perf_counter()
    require_slycot()
    if order is not None and order < problem.relative_degree:
        raise ProblemError(f"order {order} is below the plant's relative degree "
                           f"{problem.relative_degree}")
    P_tilde = problem.pseudo_plant if problem.pseudo_plant is not None \
        else default_pseudo_plant(problem)
    P_tilde = normalize_pseudo_plant(problem, P_tilde)
    lb = gamma_lower_bound(problem)
    rhos = (rho,) if rho is not None else RHO_SWEEP
    sweep, best, last_error = [], None, None
    converged = rho is not None
    prev_gamma = None
    for r in rhos:
        try:
            K, gamma, rcond, Q, v, extra = _design_once(problem, P_tilde, r, timeout_s)
        except SolverTimeout:
            raise
        except SolverError as exc:
            last_error = str(exc)
            sweep.append({"rho": r, "gamma": None, "verified_gamma": None, "error": str(exc)})
            break
        sweep.append({"rho": r, "gamma": gamma, "verified_gamma": v, "rcond": rcond})
        if v is not None and (best is None or v < best[4]):
            best = (r, K, gamma, rcond, v, Q, extra)
        if v is None and best is not None:
            break  # numerical breakdown: smaller rho only gets worse
        if prev_gamma is not None and abs(prev_gamma - gamma) <= RHO_CONVERGED * gamma:
            converged = True
            break
        prev_gamma = gamma
    info = {"sweep": sweep, "pseudo_plant": {"num": np.squeeze(ct.tf(P_tilde).num[0][0]).tolist(),
                                             "den": np.squeeze(ct.tf(P_tilde).den[0][0]).tolist()},
            "pseudo_plant_default": problem.pseudo_plant is None,
            "gamma_lower_bound": lb, "notes": list(lb["notes"])}
    if best is None:
        info["error"] = last_error or "no rho gave a stable recovered Q"
        return Design(problem.name, "hinf", SOLVER_ERROR, None, None, None, lb["value"],
                      solve_time_s=time.perf_counter() - t0, info=info)
    r, K, gamma, rcond, _, Q, extra = best
    gammas = [s["gamma"] for s in sweep if s.get("gamma") is not None]
    info.update({"rho": r, "rcond": rcond, "K_order": int(K.nstates),
                 "gamma_rho_limit_estimate": min(gammas),
                 "gamma_over_limit": gamma / min(gammas) - 1.0, "rho_converged": converged,
                 **extra})
    if not converged:
        info["notes"].append("the rho sweep stopped before hinfsyn's gamma converged (numerical "
                             "breakdown of the recovered Q at small rho): gamma may be above the "
                             "eq. (35) optimum")
    if order is not None and Q.nstates > order:
        info["unreduced_verified_gamma"] = certify(problem, Q, ["eq35"])["eq35"].norm
        Q = truncate_fast_modes(cancel_pole_zero(Q), order, problem.relative_degree)
        info["reduced_to_order"] = order
    certs = certify(problem, Q)
    if not all(c.stable for c in certs.values()):
        info["error"] = "the reduced Q is unstable"
        return Design(problem.name, "hinf", SOLVER_ERROR, None, gamma, None, lb["value"],
                      solve_time_s=time.perf_counter() - t0, info=info)
    info["certificates"] = {k: c.to_dict() for k, c in certs.items()}
    return Design(
        problem=problem.name, method="hinf", status=OPTIMAL, Q=Q, gamma=gamma,
        verified_gamma=certs["eq35"].norm, gamma_lower_bound=lb["value"],
        constraints={k: c.norm for k, c in certs.items()}, stable=True,
        relative_degree=relative_degree(Q), solve_time_s=time.perf_counter() - t0, info=info,
    )
