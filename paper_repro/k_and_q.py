"""Section IV's K and Q: the printed ones against each other and against qdesign's."""

import _common  # noqa: F401
import control as ct

import qdesign as qd
from qdesign.core.lti import zpk_data
from qdesign.harness.repro import printed_k, printed_q

p = qd.load_problem("paper")
Qp = printed_q()
QK = ct.feedback(ct.series(ct.ss(printed_k()), ct.ss(p.pseudo_plant)), 1)
print("printed K closed with P~ gives Q with poles", ct.poles(QK))
print("printed Q: eq. (35) cost", qd.certify(p, Qp)["eq35"].norm)
for d in (qd.design_hinf(p), qd.design_hinf(p, order=2), qd.design_socp(p)):
    z, pl, k = zpk_data(d.Q)
    print(f"{d.method} order {d.order}: gamma {d.verified_gamma:.6f}, Q(0) "
          f"{float(ct.dcgain(d.Q)):.5f}, pole moduli {min(abs(pl)):.4g} to "
          f"{max(abs(pl)):.4g} rad/s")
