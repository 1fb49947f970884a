"""``qdesign export``: the two filters of the DOB as second-order sections, C99 and numpy.

For a design and a sample time ``dt`` this writes into one directory

* ``filters.json``: ``{"dt", "method", "filters": {"Q": {"sos": [[b0, b1, b2, a0, a1, a2],
  ...]}, "Q_Pn_inv": {"sos": [...]}}, "costs": {...}, "checks": {...}}`` (FIR designs also
  as taps), the discretisation stated (:data:`qdesign.core.discrete.METHOD`, the simulator's);
* ``qdesign_filters.h`` / ``qdesign_filters.c``: both filters as biquad cascades in
  transposed direct form II, double or (``--float32``) float, with the DOB's two calls;
* ``qdesign_filters.py``: a small numpy reference implementation of the same cascades.

The filters as implemented (coefficients rounded to the output precision) are re-certified
before anything is written: every section stable, ``Q_d`` at DC, the rigorous upper bound of
eqs. (29), (34) and (35) of ``Q_d`` against the continuous weights up to Nyquist, and the
cascade's response against :meth:`qdesign.Design.discretize` on the unit circle. A sample
time at which ``Q_d P_nd^-1`` is unstable is refused, and so is one at which a cost grows by
more than ``max_degradation`` (unless ``force``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..certified.records import clean
from ..certified.result import Design
from ..certified.status import SOLUTION_PRESENT
from ..certified.verify import certify
from ..core.discrete import DiscreteDOB, sos_of, sos_response, sos_system, unit_circle_poles
from ..core.errors import ProblemError
from ..core.io import check_output_dir, write_json, write_text
from ..core.lti import dc_gain, freqresp
from ..core.options import check_positive
from ..core.threads import limit_blas
from ..problem.costs import costs_for
from ..sim.controllers import make_controller
from ..sim.sampled import build_loop

__all__ = ["export_design", "Export", "run_export_command", "EXPORTED_COSTS"]

EXPORTED_COSTS = ("eq29", "eq34", "eq35")
# The implemented Q_d may raise the design's objective, eq. (35), by this much (relative)
# before the export is refused. The ZOH raises |Q_d| near Nyquist, where an improper W_MD is
# largest: on the paper at 1 kHz eq. (35) grows by about 4%, eq. (34) alone by 57%.
DEFAULT_MAX_DEGRADATION = 0.05


@dataclass(frozen=True)
class Export:
    """What :func:`export_design` computed (and wrote, when ``written`` is not empty).

    Attributes
    ----------
    dt : float
    sos : dict
        ``{"Q": array, "Q_Pn_inv": array}`` as implemented (after rounding).
    costs : dict
        ``{"continuous": {...}, "discrete": {...}, "change": {...}}``: the design's costs, the
        re-certified costs of the implemented ``Q_d``, and their relative change.
    checks : dict
        Section stability, DC gain, the response match with :meth:`Design.discretize`.
    written : list of Path
    """

    dt: float
    method: str
    precision: str
    sos: dict
    costs: dict
    checks: dict
    taps: list | None = None
    written: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The ``filters.json`` payload."""
        filters = {k: {"sos": v.tolist(), "sections": int(v.shape[0])}
                   for k, v in self.sos.items()}
        if self.taps is not None:
            filters["Q"]["taps"] = self.taps
        return {"dt": self.dt, "method": self.method, "precision": self.precision,
                "filters": filters, "costs": self.costs, "checks": self.checks}


def _round(sos, float32: bool) -> np.ndarray:
    sos = np.asarray(sos, float)
    return sos.astype(np.float32).astype(float) if float32 else sos


def _section_poles(sos) -> list:
    out = []
    for row in sos:
        a = np.array([row[3], row[4], row[5]])
        a = a[: 3 if a[2] != 0 else (2 if a[1] != 0 else 1)]
        out.append(np.roots(a) if a.size > 1 else np.zeros(0))
    return out


def _checks(design, dob, sos, dt, precision) -> dict:
    """Section stability, DC gain and the cascade's match with the state-space filters."""
    out = {}
    for name, s in sos.items():
        radius = [float(np.max(np.abs(p), initial=0.0)) for p in _section_poles(s)]
        out[f"{name}_max_section_pole_radius"] = max(radius)
        out[f"{name}_sections_stable"] = bool(max(radius) < 1.0)
        out[f"{name}_coefficients_finite"] = bool(np.all(np.isfinite(s)))
    z = np.exp(1j * np.linspace(1e-6, np.pi, 4000))
    ref_q = np.asarray(dob.Q_d(z)).ravel()
    ref_f = np.asarray(dob.Q_Pn_inv(z)).ravel()
    out["Q_response_max_rel_error"] = float(np.max(np.abs(sos_response(sos["Q"], z) - ref_q))
                                            / np.max(np.abs(ref_q)))
    out["Q_Pn_inv_response_max_rel_error"] = float(
        np.max(np.abs(sos_response(sos["Q_Pn_inv"], z) - ref_f)) / np.max(np.abs(ref_f)))
    out["Q_d_dc_gain"] = float(np.real(sos_response(sos["Q"], np.array([1.0]))[0]))
    out["Q_dc_gain_design"] = dc_gain(design.Q) if not design.Q.isdtime(strict=True) \
        else float(np.real(freqresp(design.Q, np.array([0.0]))[0]))
    out["precision"] = precision
    return out


# the cascades must reproduce the state-space filters to this (relative, on the unit circle):
# float64 sections of a design in z leave ~1e-13, those of a sampled continuous Q with poles
# far beyond Nyquist ~1e-6; float32 ~1e-5 on well-placed sections. (What ships is certified
# from the cascade's own coefficients all the same; this catches a broken factorisation.)
RESPONSE_RTOL = {"float64": 1e-5, "float32": 1e-2}
# a design in z exports unchanged: its re-certified costs may move by rounding only
UNCHANGED_RTOL = 1e-6
# but a [[plants]] condition of a plant with poles on the unit circle (an integrator): the
# realisation of Delta_d Q_d, with the poles F_y's zeros cancel divided out, is accurate to a
# few 1e-6 near DC only (the double integrator's rs:heavier moves by 1.5e-5, to 0.1659073 from
# 0.1659048, the value at DC; its limit, 1, is checked on the exported value all the same)
CANCELLED_RTOL = 1e-4


def _refuse_bad_sections(checks, dt, precision, hint="") -> None:
    """No filter that fails its own check is written, ``force`` or not (``hint``: what to do)."""
    for name in ("Q", "Q_Pn_inv"):
        if not checks[f"{name}_coefficients_finite"]:
            raise ProblemError(f"{name}: a section coefficient is not finite in {precision} at "
                               f"dt = {dt:g} s; nothing written")
        if not checks[f"{name}_sections_stable"]:
            raise ProblemError(f"{name} has a section with a pole on or outside the unit "
                               f"circle after rounding to {precision} (radius "
                               f"{checks[f'{name}_max_section_pole_radius']:.12g}) at dt = "
                               f"{dt:g} s; nothing written")
        err = checks[f"{name}_response_max_rel_error"]
        if not err <= RESPONSE_RTOL[precision]:
            raise ProblemError(f"{name}: the second-order sections reproduce the filter only to "
                               f"{err:.2g} (relative) in {precision}, above "
                               f"{RESPONSE_RTOL[precision]:g}; nothing written"
                               + (" (try float64)" if precision == "float32" else hint))


def _beyond_nyquist_hint(design, dt) -> str:
    """What to say when a sampled continuous Q's sections fail: its poles beyond Nyquist."""
    if design.dt is not None:
        return ""
    fastest = float(np.max(np.abs(np.asarray(design.Q.poles())), initial=0.0))
    nyquist = np.pi / dt
    if not fastest > nyquist:
        return ""
    return (f" (the continuous Q's fastest pole, {fastest:.3g} rad/s, lies {fastest / nyquist:.3g}"
            f" times above Nyquist at dt = {dt:g} s: design Q in z at that sample time instead, "
            f"qdesign design PROBLEM --dt {dt:g})")


def _sampled_loop_radii(problem, sos, dt) -> dict:
    """Spectral radii of the problem's sampled loop with the DOB built from the cascades.

    ``{"nominal": radius, <plant>: radius, ...}``: the nominal plant and every
    ``[[plants]]`` entry; empty without a controller.
    """
    if problem.controller is None:
        return {}

    dob = DiscreteDOB(dt, "sos", sos_system(sos["Q"], dt), sos_system(sos["Q_Pn_inv"], dt))
    ctl = make_controller("C+dobc", problem, dt, Q=dob)
    out = {"nominal": build_loop(problem, ctl, dt=dt).spectral_radius()}
    for name, Pi, _ in problem.plants:
        out[name] = build_loop(problem, ctl, plant=Pi, plant_name=name, dt=dt).spectral_radius()
    return out


@limit_blas
def export_design(design, dt: float | None = None, out_dir=None, *, float32: bool = False,
                  max_degradation: float = DEFAULT_MAX_DEGRADATION, force: bool = False,
                  method: str | None = None) -> Export:
    """Discretise, re-certify and (with ``out_dir``) write the DOB filters of ``design``.

    Parameters
    ----------
    design : Design
    dt : float, optional
        Sample time (s). Default: the design's own (a Q designed in z runs only there), else
        the problem's ``[loop] dt_s``.
    out_dir : path, optional
        Where to write; nothing is written without it.
    float32 : bool
        Single-precision coefficients (re-certified after rounding).
    max_degradation : float
        A continuous design is refused when the implemented ``Q_d`` raises a cost by more
        than this (relative), unless ``force``.
    force : bool
        Write a continuous design above ``max_degradation`` all the same. It never writes a
        filter that fails its own check, breaks a condition of the problem or destabilises
        the problem's sampled loop.
    method : str, optional
        DOB filters of a continuous Q: ``exact``, ``separate`` or ``auto``.

    Raises
    ------
    ProblemError
        Without a sample time; if a section is unstable or not finite after rounding, the
        cascades miss the state-space filters, a condition of the problem (``rs:<name>``,
        ``rs:W_T``) is above 1 on the implemented ``Q_d``, the sampled loop with the exported
        filters is unstable, a design in z changes a certified cost beyond rounding, or a
        cost degrades by more than ``max_degradation`` without ``force``; nothing is written
        then.
    """
    max_degradation = check_positive(max_degradation, "max_degradation")
    if design.Q is None:
        raise ProblemError(f"the design holds no Q (status {design.status})")
    if design.status not in SOLUTION_PRESENT:
        why = design.info.get("status_reason") if isinstance(design.info, dict) else None
        raise ProblemError(f"the design is {design.status}, not an admissible Q: nothing to "
                           "export" + (f" ({why})" if why else ""))
    problem = design.problem_object()
    if dt is None:
        dt = design.dt or problem.loop_dt_s
        if dt is None:
            raise ProblemError("the design is continuous and its problem states no [loop] "
                               "dt_s: give --dt SECONDS")
    dt = check_positive(dt, "dt", upper=10.0)
    dob = design.discretize(dt, problem=problem, method=method)
    precision = "float32" if float32 else "float64"
    # a design in z: F_y = (z X)(z^-1 R) carries the model's poles as zeros by construction,
    # and those on the unit circle cancel the plant's in the loop: held exactly by its
    # sections (rounded, a double integrator's split by 1e-6 and the shipped Delta_d Q_d of a
    # [[plants]] entry kept the integrators). A sampled continuous Q has no such zeros (the
    # ZOH of Q P_n^-1 keeps one of two at z = 1): nothing is snapped there
    exact = unit_circle_poles(problem.plant, dt) if design.dt is not None else ()
    sos = {"Q": _round(sos_of(dob.Q_d), float32),
           "Q_Pn_inv": _round(sos_of(dob.Q_Pn_inv, exact), float32)}
    checks = _checks(design, dob, sos, dt, precision)
    _refuse_bad_sections(checks, dt, precision, _beyond_nyquist_hint(design, dt))
    Qi = sos_system(sos["Q"], dt)
    costs_all = costs_for(problem)
    certs = certify(problem, Qi, sections=sos["Q"], options=problem.options.certify,
                    measurement_filter=sos["Q_Pn_inv"])
    keys = [k for k in certs if k in design.constraints or costs_all[k].condition]
    cont = {k: design.constraints.get(k) for k in keys}
    disc = {k: certs[k].norm for k in keys}
    unbounded = [k for k in keys if disc[k] is None and cont[k] is not None]
    if unbounded:
        # e.g. a [[plants]] condition of a double integrator: the design's F_y cancels the
        # plant's poles at z = 1, its cascade only to the sections' rounding (its zeros there
        # split by 1e-6), and the shipped Delta_d Q_d keeps them
        k = unbounded[0]
        raise ProblemError(f"refused: the exported cascades leave {k} without a finite bound "
                           f"(certified {cont[k]:.6g} for the design's filters): "
                           + " ".join((certs[k].note or "not stable").split())
                           + "; nothing written")
    change = {k: (disc[k] / cont[k] - 1.0) if cont[k] else None for k in keys}
    peak_hz = {k: (certs[k].peak_omega_rad_s / (2 * np.pi) if certs[k].peak_omega_rad_s
                   else None) for k in keys}
    in_z = design.dt is not None
    costs = {"design": cont, "implemented": disc, "change": change,
             "implemented_method": {k: certs[k].method for k in keys},
             "peak_hz": peak_hz, "max_degradation": max_degradation,
             "designed_in_z": in_z,
             # the names of 0.1, for one release
             "continuous": cont, "discrete": disc,
             "discrete_method": {k: certs[k].method for k in keys}}
    broken = [k for k in keys if costs_all[k].condition and disc[k] is not None and disc[k] > 1]
    if broken:
        raise ProblemError("refused: the implemented Q_d breaks the problem's condition "
                           + ", ".join(f"{k} = {disc[k]:.6g} > 1 at {peak_hz[k]:.4g} Hz"
                                       for k in broken)
                           + f" at dt = {dt:g} s; design it at this dt (qdesign design P, "
                             "which designs in z at the problem's [loop] dt_s)")
    radii = _sampled_loop_radii(problem, sos, dt)
    rho = radii.get("nominal")
    checks["sampled_loop_spectral_radius"] = rho
    checks["sampled_loop_spectral_radius_plants"] = {k: v for k, v in radii.items()
                                                     if k != "nominal"}
    checks["filter_poles"] = DiscreteDOB(dt, "sos", Qi, sos_system(sos["Q_Pn_inv"], dt)) \
        .poles_report()
    bad = {k: v for k, v in radii.items() if not v < 1.0}
    if bad:
        where = ", ".join(("the nominal plant" if k == "nominal" else f"plant {k}")
                          + f" (spectral radius {v:.6g})" for k, v in bad.items())
        raise ProblemError(f"refused: with the exported filters the problem's sampled loop "
                           f"({problem.controller_name}, dt = {dt:g} s, "
                           f"{problem.loop.delay_samples} samples of delay) is unstable on "
                           f"{where}; design it at this dt (qdesign design P)")
    if in_z:
        on_circle = unit_circle_poles(problem.plant, dt).size > 0

        def limit(k):  # a [[plants]] condition of a plant with poles on the unit circle
            return CANCELLED_RTOL if on_circle and costs_all[k].sampled is not None \
                else UNCHANGED_RTOL

        moved = [k for k in keys if change[k] is not None and abs(change[k]) > limit(k)
                 and not float32]
        if moved:
            raise ProblemError("the exported cascades change the design's certified costs ("
                               + ", ".join(f"{k} {change[k]:+.2e}" for k in moved)
                               + "); nothing written")
    else:
        # the objective, eq. (35), decides; its parts' changes are reported beside it (the
        # ZOH raises |Q_d| near Nyquist, where an improper W_MD is largest: eq. (34) alone
        # grows by 55% on the paper at 1 kHz)
        worse = [k for k in ("eq35",) if change.get(k) is not None and change[k] > max_degradation]
        if worse and not force:
            k = worse[0]
            raise ProblemError(
                f"refused: at dt = {dt:g} s the sampled continuous Q raises {k} to "
                f"{disc[k]:.6g} against {cont[k]:.6g} ({change[k]:+.2%} at "
                f"{peak_hz[k]:.4g} Hz, above the limit {max_degradation:g}); design it at this "
                f"dt instead (qdesign design P without --continuous), or pass --force")
    taps = None
    if design.info.get("basis") == "fir":
        taps = [float(x) for x in _impulse(dob.Q_d, dob.Q_d.nstates + 1)]
    result = Export(dt, dob.method, precision, sos, costs, checks, taps)
    if out_dir is None:
        return result
    return _write(result, Path(out_dir))


def _impulse(sys, n):
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    h, x = [float(D[0, 0])], B.copy()
    for _ in range(n - 1):
        h.append(float((C @ x)[0, 0]))
        x = A @ x
    return np.asarray(h)


def _c_array(name, sos, ctype):
    rows = ",\n".join("    {" + ", ".join(f"{v:.17g}" for v in row) + "}" for row in sos)
    return f"const {ctype} {name}[{sos.shape[0]}][6] = {{\n{rows}\n}};\n"


def _header(res: Export) -> str:
    ctype = "float" if res.precision == "float32" else "double"
    nq, nf = res.sos["Q"].shape[0], res.sos["Q_Pn_inv"].shape[0]
    return f"""/* DOB filters exported by qdesign: Q_d and Q_d P_nd^-1 at dt = {res.dt!r} s.
 * Discretisation: {res.method}.
 * Biquad cascades in transposed direct form II, {ctype} precision.
 * Use, each control period:  u = C(-y) - qd_dob_estimate(&dob, y);  qd_dob_update(&dob, u);
 */
#ifndef QDESIGN_FILTERS_H
#define QDESIGN_FILTERS_H

typedef {ctype} qd_real;

#define QD_DT {res.dt!r}
#define QD_Q_SECTIONS {nq}
#define QD_QPINV_SECTIONS {nf}

extern const qd_real qd_Q_sos[QD_Q_SECTIONS][6];
extern const qd_real qd_QPinv_sos[QD_QPINV_SECTIONS][6];

typedef struct {{ qd_real s[QD_Q_SECTIONS][2]; }} qd_Q_state;
typedef struct {{ qd_real s[QD_QPINV_SECTIONS][2]; }} qd_QPinv_state;
typedef struct {{ qd_Q_state q; qd_QPinv_state f; }} qd_dob_state;

/* one sample of a cascade: y = H(x), states advanced */
qd_real qd_sos_step(const qd_real (*sos)[6], qd_real (*state)[2], int sections, qd_real x);
/* the output a cascade gives before its input is known (a strictly proper cascade) */
qd_real qd_sos_peek(const qd_real (*sos)[6], const qd_real (*state)[2], int sections);

void qd_Q_reset(qd_Q_state *st);
qd_real qd_Q_step(qd_Q_state *st, qd_real x);
void qd_QPinv_reset(qd_QPinv_state *st);
qd_real qd_QPinv_step(qd_QPinv_state *st, qd_real x);

void qd_dob_reset(qd_dob_state *st);
/* disturbance estimate d_hat = (Q P_n^-1) y - Q u_prev, from the measurement y */
qd_real qd_dob_estimate(qd_dob_state *st, qd_real y);
/* feed the command u applied this period into Q */
void qd_dob_update(qd_dob_state *st, qd_real u);

#endif
"""


def _source(res: Export) -> str:
    ctype = "float" if res.precision == "float32" else "double"
    arrays = _c_array("qd_Q_sos", res.sos["Q"], "qd_real") + \
        _c_array("qd_QPinv_sos", res.sos["Q_Pn_inv"], "qd_real")
    return f"""/* DOB filters exported by qdesign ({ctype}); see qdesign_filters.h. */
#include "qdesign_filters.h"

{arrays}
qd_real qd_sos_step(const qd_real (*sos)[6], qd_real (*state)[2], int sections, qd_real x)
{{
    for (int k = 0; k < sections; ++k) {{
        const qd_real *c = sos[k];
        qd_real y = c[0] * x + state[k][0];
        state[k][0] = c[1] * x - c[4] * y + state[k][1];
        state[k][1] = c[2] * x - c[5] * y;
        x = y;
    }}
    return x;
}}

qd_real qd_sos_peek(const qd_real (*sos)[6], const qd_real (*state)[2], int sections)
{{
    qd_real x = 0;
    for (int k = 0; k < sections; ++k) x = sos[k][0] * x + state[k][0];
    return x;
}}

void qd_Q_reset(qd_Q_state *st)
{{
    for (int k = 0; k < QD_Q_SECTIONS; ++k) st->s[k][0] = st->s[k][1] = 0;
}}

qd_real qd_Q_step(qd_Q_state *st, qd_real x)
{{
    return qd_sos_step(qd_Q_sos, st->s, QD_Q_SECTIONS, x);
}}

void qd_QPinv_reset(qd_QPinv_state *st)
{{
    for (int k = 0; k < QD_QPINV_SECTIONS; ++k) st->s[k][0] = st->s[k][1] = 0;
}}

qd_real qd_QPinv_step(qd_QPinv_state *st, qd_real x)
{{
    return qd_sos_step(qd_QPinv_sos, st->s, QD_QPINV_SECTIONS, x);
}}

void qd_dob_reset(qd_dob_state *st)
{{
    qd_Q_reset(&st->q);
    qd_QPinv_reset(&st->f);
}}

qd_real qd_dob_estimate(qd_dob_state *st, qd_real y)
{{
    qd_real qu = qd_sos_peek(qd_Q_sos, (const qd_real (*)[2])st->q.s, QD_Q_SECTIONS);
    return qd_QPinv_step(&st->f, y) - qu;
}}

void qd_dob_update(qd_dob_state *st, qd_real u)
{{
    (void)qd_Q_step(&st->q, u);
}}
"""


def _python(res: Export) -> str:
    def arr(sos):
        return "np.array([\n" + "".join(
            "    [" + ", ".join(f"{v:.17g}" for v in row) + "],\n" for row in sos) + "])"

    return f'''"""DOB filters exported by qdesign: a numpy reference of the C cascades (TDF-II).

dt = {res.dt!r} s; discretisation: {res.method}; {res.precision} coefficients.
"""

import numpy as np

DT = {res.dt!r}
Q_SOS = {arr(res.sos["Q"])}
Q_PN_INV_SOS = {arr(res.sos["Q_Pn_inv"])}


class Cascade:
    """A biquad cascade in transposed direct form II, stepped sample by sample."""

    def __init__(self, sos):
        self.sos = np.asarray(sos, float)
        self.s = np.zeros((self.sos.shape[0], 2))

    def step(self, x):
        for k, (b0, b1, b2, a0, a1, a2) in enumerate(self.sos):
            y = b0 * x + self.s[k, 0]
            self.s[k, 0] = b1 * x - a1 * y + self.s[k, 1]
            self.s[k, 1] = b2 * x - a2 * y
            x = y
        return x

    def filter(self, x):
        return np.array([self.step(v) for v in np.asarray(x, float)])


class DOB:
    """``d_hat = (Q P_n^-1) y - Q u``: call estimate(y), then update(u) each period."""

    def __init__(self):
        self.q, self.f = Cascade(Q_SOS), Cascade(Q_PN_INV_SOS)

    def estimate(self, y):
        x = 0.0
        for k, row in enumerate(self.q.sos):
            x = row[0] * x + self.q.s[k, 0]
        return self.f.step(y) - x

    def update(self, u):
        self.q.step(u)
'''


def _write(res: Export, out: Path) -> Export:
    """Write the four files (each atomically) once everything has passed."""
    check_output_dir(out, "--out")
    written = [write_json(out / "filters.json", clean(res.to_dict())),
               write_text(out / "qdesign_filters.h", _header(res)),
               write_text(out / "qdesign_filters.c", _source(res)),
               write_text(out / "qdesign_filters.py", _python(res))]

    return replace(res, written=written)


def run_export_command(args) -> int:
    """``qdesign export DESIGN.json [--dt S] --out DIR``: the table of costs moved, the files."""
    design = Design.from_json(args.design)
    res = export_design(design, args.dt, args.out, float32=args.float32,
                        max_degradation=args.max_degradation or DEFAULT_MAX_DEGRADATION,
                        force=args.force,
                        method=args.method)
    print(f"{design.method} design on '{design.problem}' (order {design.order}) at dt = "
          f"{res.dt:g} s, {res.precision}: Q in {res.sos['Q'].shape[0]} sections, "
          f"Q P_n^-1 in {res.sos['Q_Pn_inv'].shape[0]}")
    kind = "designed in z" if res.costs["designed_in_z"] else "continuous"
    print(f"{'cost':12s} {'design (' + kind + ')':>26s} {'implemented (bound)':>20s} "
          f"{'change':>10s}")
    for k, c in res.costs["design"].items():
        d, ch = res.costs["implemented"][k], res.costs["change"][k]
        cs = f"{c:.6g}" if c is not None else "-"
        ds = f"{d:.6g}" if d is not None else "-"
        chs = f"{ch:+.2e}" if ch is not None else "-"
        print(f"{k:12s} {cs:>26s} {ds:>20s} {chs:>10s}")
    ck = res.checks
    print(f"Q_d(1) = {ck['Q_d_dc_gain']:.6g} (design Q(0) = {ck['Q_dc_gain_design']:.6g}); "
          f"sections stable: Q {ck['Q_sections_stable']}, Q_Pn_inv "
          f"{ck['Q_Pn_inv_sections_stable']}; SOS vs state space: "
          f"{ck['Q_response_max_rel_error']:.1e}, {ck['Q_Pn_inv_response_max_rel_error']:.1e}")
    if ck.get("sampled_loop_spectral_radius") is not None:
        plants = ck.get("sampled_loop_spectral_radius_plants") or {}
        more = f"; on {len(plants)} [[plants]] entries at most {max(plants.values()):.6g}" \
            if plants else ""
        print(f"sampled loop with the exported filters: spectral radius "
              f"{ck['sampled_loop_spectral_radius']:.6g} (stable){more}")
    poles = ck.get("filter_poles") or {}
    for f in poles.get("flagged", []):
        print(f"note: {f['filter']} has a pole within {poles['distance']:g} of the unit circle "
              f"(radius {f['radius']:.6g} at {f['freq_hz']:.4g} Hz): it rings there for "
              "hundreds of samples on a plant that differs from P_n")
    for path in res.written:
        print(f"wrote {path}")
    return 0
