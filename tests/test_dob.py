import control as ct
import numpy as np

from qdesign.core.dob import S_DOB, T_DOB, S_clo, T_clo, check_eq28, check_eq33, eq33_bound
from qdesign.core.lti import freqresp

s = ct.tf("s")
W = np.logspace(-2, 4, 400)
Q = ct.ss(1 / (0.01 * s + 1) ** 2)
DELTA = ct.ss(0.3 * (s + 1) / (0.1 * s + 1))  # a stable multiplicative perturbation
L = ct.tf([1210.0], [7.5e-5, 0.076, 1.0])  # a stand-in loop


def test_sdob_tdob_eqs_19_20():
    q, d = freqresp(Q, W), freqresp(DELTA, W)
    np.testing.assert_allclose(freqresp(S_DOB(Q, DELTA), W), (1 - q) / (1 + d * q),
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(freqresp(T_DOB(Q, DELTA), W), (1 + d) * q / (1 + d * q),
                               rtol=1e-10, atol=1e-14)
    # S + T = 1 for every Delta
    np.testing.assert_allclose(freqresp(S_DOB(Q, DELTA), W) + freqresp(T_DOB(Q, DELTA), W),
                               np.ones_like(W), rtol=1e-10, atol=1e-12)


def test_delta_zero_reduces_to_eq_21():
    q = freqresp(Q, W)
    np.testing.assert_allclose(freqresp(S_DOB(Q), W), 1 - q, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(freqresp(T_DOB(Q), W), q, rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(S_DOB(Q, 0.0), W), 1 - q, rtol=1e-12, atol=1e-14)


def test_sclo_tclo_eqs_24_25():
    q, lw = freqresp(Q, W), freqresp(L, W)
    np.testing.assert_allclose(freqresp(S_clo(Q, L), W), (1 - q) / (1 + lw), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(freqresp(T_clo(Q, L), W), (lw + q) / (1 + lw), rtol=1e-9, atol=0)
    np.testing.assert_allclose(freqresp(S_clo(Q, L), W) + freqresp(T_clo(Q, L), W),
                               np.ones_like(W), rtol=1e-10, atol=1e-12)


def test_eq28_holds_and_fails():
    WP = ct.tf([1.0], [1.0, 1.0])
    ok = check_eq28(WP, L, ct.tf([20.0], [1.0, 1.0]), W)
    assert ok.holds and ok.worst_ratio < 1
    bad = check_eq28(WP, L, ct.tf([0.1], [1.0, 1.0]), W)
    assert not bad.holds and bad.worst_ratio > 1


def test_eq33_bound_and_check():
    WM = ct.tf([0.008, 1.0], [2.0])
    rhs = eq33_bound(WM, L, W)
    lw = freqresp(L, W)
    np.testing.assert_allclose(rhs, np.abs((1 + lw) / freqresp(WM, W)) - np.abs(lw),
                               rtol=1e-12, atol=0)
    # a W_MD^-1 far below the bound passes; one above it fails
    assert check_eq33(ct.tf([100.0], [1.0]), WM, L, W[W < 1]).holds
    assert not check_eq33(ct.tf([1e-3], [1.0]), WM, L, W).holds
