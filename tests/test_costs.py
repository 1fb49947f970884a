"""The cost registry: every face of every cost agrees with every other (issue #13)."""

import control as ct
import numpy as np
import pytest
from reference_cases import PAPER_TOML, paper_printed_q

import qdesign as qd
from qdesign.core.lti import freqresp, ss_response
from qdesign.problem.costs import (
    ALIASES,
    REGISTRY,
    Component,
    Cost,
    costs_for,
    hardable_keys,
    resolve_key,
    table_columns,
)

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("costs")

W = np.logspace(-2, 6, 700)

MEASURED = PAPER_TOML + (
    "[weights.W_T]\nnum = [0.2, 1.0]\nden = [0.002, 1.0]\n"
    "[[plants]]\nname = 'ccw'\nnum = [2.0]\nden = [9.0e-5, 0.091, 1.0]\n"
    "[[measurements]]\nname = 'sweep'\nfreq_hz = [0.5, 1, 2, 5, 10, 20, 50, 100, 200]\n"
    "mag_db = [6.7, 6.6, 6.3, 4.8, 1.8, -3.0, -11.0, -17.5, -25.0]\n"
    "phase_deg = [-12.0, -25.0, -44.0, -67.0, -78.0, -87.0, -100.0, -119.0, -140.0]\n"
)


def _designs(problem):
    return [paper_printed_q(), qd.design_hinf(problem).Q,
            qd.design_socp(problem, order=12, continuous=True).Q]


@pytest.fixture(scope="module")
def paper_designs(paper):
    return _designs(paper)


def _system_gain(sys, w):
    resp = ss_response(sys, 1j * w)
    return np.sqrt(np.sum(np.abs(resp[:, 0, :]) ** 2, axis=0))


def test_registry_walk_grid_against_system(paper, paper_designs):
    """Each cost's grid expression is the gain of the LTI system its certificate uses."""
    costs = costs_for(paper)
    assert set(costs) >= {"eq27", "eq29", "eq31", "eq34", "eq35"}
    for Q in paper_designs:
        q = freqresp(Q, W)
        for key, cost in costs.items():
            grid = cost.on_grid(paper, q, W)
            if cost.components is None:  # eq. (32): a pointwise weight, certified through eq31
                assert cost.certified_by == "eq31"
                # |Q| <= |W_M^-1 (1+L)| - |L| implies |W_M (L+Q)/(1+L)| <= 1 (triangle)
                ok = grid <= 1
                eq31 = costs["eq31"].on_grid(paper, q, W)
                assert np.all(eq31[ok] <= 1 + 1e-12)
                continue
            np.testing.assert_allclose(grid, _system_gain(cost.system(paper, Q), W),
                                       rtol=1e-8, atol=1e-12, err_msg=key)


def test_registry_walk_cone_matches_grid(paper):
    """The cone face is the grid face: ||[c + M theta; d]|| at each point."""
    from qdesign.routes.socp import make_basis

    b = make_basis(paper, "poles", 8)
    theta = np.linspace(0.1, 0.3, b.size)
    phi = b.evaluate(W)
    q = phi @ theta
    for key, cost in costs_for(paper).items():
        term = cost.term(paper, phi, W, hard=False)
        const = 0.0 if term.constant is None else term.constant ** 2
        vals = np.sqrt(sum(np.abs(c + M @ theta) ** 2 for c, M in zip(term.offsets,
                                                                        term.matrices))
                       + const)
        np.testing.assert_allclose(vals, cost.on_grid(paper, q, W), rtol=1e-10, atol=1e-14,
                                   err_msg=key)


def test_condition_family_on_plants_and_measurements():
    p = qd.problem_from_toml_text(MEASURED, name="measured")
    costs = costs_for(p)
    assert [k for k in costs if k.startswith("rs:")] == ["rs:W_T", "rs:ccw", "rs:sweep"]
    assert all(costs[k].condition for k in ("rs:W_T", "rs:ccw", "rs:sweep"))
    Q = qd.design_hinf(qd.load_problem("paper")).Q
    # a plant's condition: the gain of Delta_i Q, Delta_i = P_i/P_n - 1
    P_i = p.plants[0][1]
    delta = freqresp(P_i, W) / freqresp(p.plant, W) - 1
    np.testing.assert_allclose(costs["rs:ccw"].on_grid(p, freqresp(Q, W), W),
                               np.abs(delta * freqresp(Q, W)), rtol=1e-9, atol=1e-14)
    # a measurement's condition lives on its own points
    m = p.measurements[0]
    wm, dm = costs["rs:sweep"].points(p)
    np.testing.assert_allclose(wm, m.omega_rad_s, rtol=0, atol=0)
    np.testing.assert_allclose(dm, m.response / freqresp(p.plant, wm) - 1, rtol=1e-12, atol=0)
    cert = qd.certify(p, Q)["rs:sweep"]
    assert cert.method == "data" and cert.certified
    np.testing.assert_allclose(cert.norm, np.max(np.abs(dm * freqresp(Q, wm))), rtol=1e-12,
                               atol=0)


def test_keys_name_their_equation_and_aliases_stay_in_json(paper, paper_hinf):
    assert resolve_key("eq30") == "eq31" and resolve_key("eq18") == "rs:W_T"
    assert ALIASES == {"eq30": "eq31", "eq18": "rs:W_T"}
    assert table_columns() == ["eq27", "eq29", "eq31", "eq34", "eq35"]
    assert set(hardable_keys()) == {"eq27", "eq29", "eq31", "eq34", "eq30"}
    data = paper_hinf.to_dict()
    assert data["constraints"]["eq30"] == data["constraints"]["eq31"]
    assert data["key_aliases"] == {"eq30": "eq31"}
    # the old key still works where a user names a cost
    d = qd.design_socp(paper, continuous=True, order=8, hard=["eq30"])
    assert d.info["hard"] == ["eq31"]


def test_adding_a_cost_is_one_entry():
    """The README's contributor example: a new cost defined once has every face."""
    noise = Cost("noise", "||W_N Q||: measurement noise into the command",
                 components=lambda p: [Component(ct.tf([0.01, 0.0], [1e-3, 1.0]))])
    p = qd.load_problem("paper")
    Q = qd.design_hinf(p).Q
    q = freqresp(Q, W)
    expected = np.abs(freqresp(ct.tf([0.01, 0.0], [1e-3, 1.0]), W) * q)
    np.testing.assert_allclose(noise.on_grid(p, q, W), expected, rtol=1e-10, atol=0)
    np.testing.assert_allclose(_system_gain(noise.system(p, Q), W), expected, rtol=1e-8,
                               atol=1e-14)
    cert = qd.hinf_norm(noise.system(p, Q))
    assert cert.certified and cert.norm >= expected.max() * (1 - 1e-9)
    assert "noise" not in REGISTRY  # defining it registered nothing behind anyone's back


def test_square_completion_is_exact_where_a_weight_vanishes():
    """Two components, one gain zero at some points, offsets that nearly cancel elsewhere."""
    from qdesign.core.cone import complete_square

    rng = np.random.default_rng(3)
    n = 200
    c = [rng.normal(size=n) + 1j * rng.normal(size=n) for _ in range(3)]
    g = [rng.normal(size=n) + 1j * rng.normal(size=n) for _ in range(3)]
    for gj in g:
        gj[:20] = 0.0  # no Q dependence at all there
    c[1][20:40] = c[0][20:40] * g[1][20:40] / g[0][20:40]  # c parallel to g: d -> 0 (partly)
    a, r, d = complete_square(c, g)
    for q in (0.0, 1.0 - 2.0j, 1e3j):
        lhs = sum(np.abs(cj + gj * q) ** 2 for cj, gj in zip(c, g))
        np.testing.assert_allclose(np.abs(a + r * q) ** 2 + d**2, lhs, rtol=1e-12, atol=1e-12)
    assert np.all(d >= 0) and np.all(r >= 0)
