import control as ct
import numpy as np
import pytest

from qdesign import ProblemError
from qdesign.core.lti import (
    balance,
    freqresp,
    relative_degree,
    section_ss,
    sorted_roots,
    ss_from_dict,
    ss_to_dict,
    stack_outputs,
    tf_from_coeffs,
    weighted,
    zeros,
    zpk_data,
    zpk_to_ss,
)

s = ct.tf("s")
W = np.logspace(-2, 5, 300)


@pytest.mark.parametrize("sys, r", [
    (1 / (s + 1), 1), ((s + 2) / (s**2 + 3 * s + 1), 1), (1 / (s + 1) ** 3, 3),
    ((s + 1) / (s + 2), 0), ((0.05 * s + 1) / 3.8, -1),
])
def test_relative_degree_tf_and_ss(sys, r):
    assert relative_degree(sys) == r
    if r >= 0:
        assert relative_degree(ct.ss(sys)) == r


def test_zeros_survive_a_wide_pole_spread():
    # poles from -59.5 to -4e11: slycot's ab08nd (control.zeros) returns no finite zero here
    z = np.array([-20 - 98j, -20 + 98j])
    p = np.array([-4e11, -2374, -59.5, -20 - 97.9j, -20 + 97.9j])
    sys = zpk_to_ss(z, p, 5e16)
    np.testing.assert_allclose(zeros(sys), sorted_roots(z), rtol=1e-6, atol=0)
    assert relative_degree(sys) == 3


def test_zpk_roundtrip_keeps_response():
    z, p, k = [-3.0, -1 + 2j, -1 - 2j], [-0.5, -10.0, -2 + 5j, -2 - 5j, -7e4], 123.0
    sys = zpk_to_ss(z, p, k)
    x = 1j * W
    ref = k * np.prod([x - zi for zi in z], axis=0) / np.prod([x - pi for pi in p], axis=0)
    np.testing.assert_allclose(freqresp(sys, W), ref, rtol=1e-9, atol=0)
    z2, p2, k2 = zpk_data(sys)
    # (zpk_data's roots in sorted_roots' order: a conjugate pair whose real parts differ by
    # rounding stays in order)
    np.testing.assert_allclose(z2, sorted_roots(z), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(p2, sorted_roots(p), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(k2, k, rtol=1e-9, atol=0)


def test_zpk_improper_is_refused():
    with pytest.raises(ProblemError, match="improper"):
        zpk_to_ss([-1.0, -2.0], [-3.0], 1.0)


def test_weighted_improper_weight_matches_pointwise_product():
    Wmd = (0.05 * s + 1) / 3.8
    G = ct.ss(1 / (1e-4 * s**2 + 0.004 * s + 1))
    WG = weighted(Wmd, G)
    np.testing.assert_allclose(freqresp(WG, W), freqresp(Wmd, W) * freqresp(G, W),
                               rtol=1e-10, atol=0)
    both = weighted((s**2 + 3 * s + 5) / (s + 7), ct.ss(1 / (s + 1) ** 3), keep_input=True)
    x = 1j * W
    resp = np.asarray(both(x)).reshape(2, 1, -1)
    np.testing.assert_allclose(resp[0, 0], 1 / (x + 1) ** 3, rtol=1e-10, atol=0)
    np.testing.assert_allclose(resp[1, 0], (x**2 + 3 * x + 5) / (x + 7) / (x + 1) ** 3,
                               rtol=1e-9, atol=0)


def test_weighted_drops_the_rounding_of_its_division_without_a_warning():
    """1/P_n of the belt axis (a cubic over 8e7): polydiv leaves 9e-10 of rounding where the
    remainder is zero, which scipy trimmed with a BadCoefficients warning on every DOB of
    that plant; no warning now, the same response (eq. (34)'s improper weights the same)."""
    import warnings

    from scipy.signal import BadCoefficients

    W = ct.tf([1.0, 2220.0, 444000.0, 8e6], [8e7])
    G = ct.ss(ct.tf([1.0], [1.0, 3.0, 3.0, 1.0]))
    w = np.logspace(-2, 4, 50)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BadCoefficients)
        WG = weighted(W, G)
    np.testing.assert_allclose(freqresp(WG, w), freqresp(W, w) * freqresp(G, w), rtol=1e-10,
                               atol=0)
    assert WG.nstates == G.nstates


def test_weighted_refuses_improper_product():
    with pytest.raises(ProblemError, match="is improper"):
        weighted(s**2 / 1, ct.ss(1 / (s + 1)))


def test_freqresp_ss_matches_python_control():
    sys = ct.ss(ct.tf([1, 2, 3], [1, 4, 5, 6]))
    np.testing.assert_allclose(freqresp(sys, W), np.asarray(sys(1j * W)), rtol=1e-10, atol=0)
    d = ct.c2d(sys, 1e-3)
    w = np.logspace(-1, np.log10(np.pi / 1e-3), 50)
    np.testing.assert_allclose(freqresp(d, w), np.asarray(d(np.exp(1j * w * 1e-3))),
                               rtol=1e-10, atol=0)


def test_balance_is_a_similarity():
    sys = ct.ss(np.array([[-1.0, 1e8], [0, -2.0]]), [[0.0], [1e-4]], [[1e-3, 0]], 0)
    b = balance(sys)
    np.testing.assert_allclose(freqresp(b, W), freqresp(sys, W), rtol=1e-10, atol=0)
    assert np.abs(b.A).max() < np.abs(sys.A).max()


def test_stack_and_dict_roundtrip():
    a, b = ct.ss(1 / (s + 1)), ct.ss((s + 3) / (s + 4))
    st = stack_outputs(a, b)
    assert st.noutputs == 2 and st.ninputs == 1 and st.nstates == 2
    back = ss_from_dict(ss_to_dict(st))
    np.testing.assert_allclose(back.A, st.A, rtol=0, atol=0)


def test_tf_from_coeffs_strips_leading_zeros():
    G = tf_from_coeffs([0.0, 0.0, 2.0], [0.0, 1.0, 1.0])
    assert relative_degree(G) == 1
    with pytest.raises(ProblemError, match="x.den is all zero"):
        tf_from_coeffs([1.0], [0.0], what="x")


def test_block_triangular_response_matches_dense_solves():
    """The forward substitution over 1x1/2x2 blocks equals a dense solve at every point."""
    from qdesign.core.lti import _triangular_blocks, ss_response

    rng = np.random.default_rng(7)
    n = 9
    A = np.tril(rng.normal(size=(n, n)))
    A[0, 1], A[4, 5] = 2.0, -1.5  # two 2x2 blocks: (0, 1) and (4, 5)
    B, C, D = rng.normal(size=(n, 2)), rng.normal(size=(3, n)), rng.normal(size=(3, 2))
    sys = ct.ss(A, B, C, D)
    assert _triangular_blocks(A) == [(0, 2), (2, 1), (3, 1), (4, 2), (6, 1), (7, 1), (8, 1)]
    x = 1j * np.logspace(-2, 2, 50) + 0.1
    got = ss_response(sys, x)
    want = np.stack([C @ np.linalg.solve(xi * np.eye(n) - A, B) + D for xi in x], axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    A[2, 3] = A[3, 4] = 1.0  # two superdiagonal entries in a row couple a 3x3 block: dense
    assert _triangular_blocks(A) is None


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_laguerre_rows_are_read_by_their_recursion_and_match_dense_solves(dt):
    """A Laguerre network's rows are scaled copies of the row above (its all-pass cascade):
    forward substitution reads them in O(1) per row and still equals a dense solve."""
    from qdesign.core.lti import _couplings, _triangular_blocks, ss_response
    from qdesign.routes.basis.laguerre import laguerre_basis

    basis = laguerre_basis(300.0, 24, 2) if dt is None else laguerre_basis(0.7, 24, 2, dt)
    net = basis.network()
    kinds = [c[0] for c in _couplings(net.A, _triangular_blocks(net.A))]
    assert kinds.count("scaled") >= 20
    x = 1j * np.logspace(0, 4, 40) if dt is None else np.exp(1j * np.linspace(0, 3.1, 40))
    got = ss_response(net, x)
    want = np.stack([net.C @ np.linalg.solve(xi * np.eye(net.nstates) - net.A, net.B)
                     for xi in x], axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13)
    A = net.A.copy()
    A[10, 2] *= 1 + 1e-6  # one entry off the pattern: that row is read in full
    kinds = [c[0] for c in _couplings(A, _triangular_blocks(A))]
    assert kinds[10] == "rows" and kinds.count("scaled") >= 19


def test_response_and_derivative_is_the_derivative_systems_response():
    """``G`` and ``z G'`` from two order-n solves equal the order-2n derivative system's
    response (bound_discrete's realisation), on a triangular Q and on a dense one."""
    from qdesign.certified.bound_discrete import _derivative_systems
    from qdesign.core.lti import response_and_derivative, ss_response
    from qdesign.routes.basis.laguerre import laguerre_basis

    basis = laguerre_basis(0.6, 12, 1, 1e-3)
    rng = np.random.default_rng(3)
    tri = basis.realize(rng.normal(size=basis.size))
    dense = ct.ss(ct.tf([1.0, 0.2, 0.3], [1.0, -0.5, 0.4, 0.1], 1e-3))
    z = np.exp(1j * np.linspace(0.0, np.pi, 33) * (1 - 1e-6))
    for Q in (tri, dense):
        g, zg = response_and_derivative(Q, z)
        np.testing.assert_allclose(g, ss_response(Q, z)[0, 0], rtol=1e-12, atol=0)
        want = ss_response(_derivative_systems(Q)[0], z)[0, 0]
        np.testing.assert_allclose(zg, want, rtol=1e-11, atol=1e-12 * np.abs(want).max())
        # and it is z G'(z): a central difference along the circle, to its truncation
        h = 1e-6
        fd = (ss_response(Q, z * np.exp(1j * h))[0, 0]
              - ss_response(Q, z * np.exp(-1j * h))[0, 0]) / (2j * h)
        np.testing.assert_allclose(zg, fd, rtol=1e-6, atol=1e-8 * np.abs(want).max())


def test_the_dense_resolvent_solves_in_chunks_as_one_batch():
    """A dense A large enough that its batched solves run in chunks (order 150: 88 points a
    chunk): the same values as one solve per point."""
    from qdesign.core.lti import Resolvent

    rng = np.random.default_rng(5)
    n = 150
    A = rng.normal(size=(n, n)) / (2 * np.sqrt(n))  # spectral radius about 1/2: stable in z
    sys = ct.ss(A, rng.normal(size=(n, 1)), rng.normal(size=(1, n)), [[0.0]], 1e-3)
    z = np.exp(1j * np.linspace(0.0, np.pi, 200))
    g, _ = Resolvent(sys).response_and_derivative(z)
    want = np.array([(sys.C @ np.linalg.solve(zi * np.eye(n) - A, sys.B))[0, 0] for zi in z])
    np.testing.assert_allclose(g, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


def test_sorted_roots_keeps_a_conjugate_pair_whose_real_parts_differ_by_rounding():
    # np.sort_complex puts -1 + 2j first when the pair's real parts are -1 - 1e-16 and -1
    r = np.array([-0.9999999999999999 - 2j, -1.0000000000000002 + 2j, -3.0])
    np.testing.assert_array_equal(sorted_roots(r), [-3.0, -0.9999999999999999 - 2j,
                                                    -1.0000000000000002 + 2j])
    assert np.sort_complex(r)[1].imag > 0  # what it replaces does swap them


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_a_section_in_companion_form_is_python_controls_section(dt):
    # section_ss against control.ss(control.tf(num, den)) on random sections of degree 0-2
    # (the same response to 1e-10; 2e-13 measured on these), the same number of states, and a
    # section with a common root or a zero numerator cancelled as python-control does
    rng = np.random.default_rng(5)
    w = np.logspace(-1, 3, 40) if dt is None else np.linspace(0.1, 3000.0, 40)
    for _ in range(200):
        n = int(rng.integers(0, 3))
        den = np.concatenate([[rng.uniform(0.5, 2.0)], 10 * rng.standard_normal(n)])
        num = rng.standard_normal(int(rng.integers(0, n + 1)) + 1)
        ours = section_ss(num, den, dt)
        ref = ct.ss(ct.tf(num, den) if dt is None else ct.tf(num, den, dt))
        assert ours.nstates == ref.nstates and ours.dt == ref.dt
        np.testing.assert_allclose(freqresp(ours, w), freqresp(ref, w), rtol=1e-10, atol=1e-14)
    for num, den in (([1.0, 2.0], [1.0, 2.0]), ([1.0, 3.0, 2.0], [1.0, 4.0, 3.0]),
                     ([0.0], [1.0, 4.0, 3.0])):
        assert section_ss(num, den).nstates == ct.ss(ct.tf(num, den)).nstates < len(den) - 1
