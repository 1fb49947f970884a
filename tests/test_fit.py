"""From a sweep to a problem file (issue #18): P_n and W_MD fitted to noisy sweeps of known
models, checked against the truth; ``qdesign init --from`` and the file it writes."""

import json
import re

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign import fit
from qdesign.cli import main
from qdesign.core.errors import ProblemError
from qdesign.problem.measurement import from_frd

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("fit")

NOISE = 0.01  # complex Gaussian noise, relative, per point (1% in each of re and im)


def _rigid(s):
    return 50.0 / ((0.02 * s + 1) * (0.002 * s + 1))


def _two_mass(s, k=1.0):
    # the rigid body times a resonance at 1500 rad/s (239 Hz), zeta 0.05
    wr = 1500.0
    return k * _rigid(s) * wr ** 2 / (s ** 2 + 2 * 0.05 * wr * s + wr ** 2)


def _rd3(s):
    return 20.0 / ((s / 30 + 1) * (s / 200 + 1) * (s / 900 + 1))


def _delayed(s):
    return _rigid(s) * np.exp(-s * 1e-3)


TRUTHS = {"two_mass": _two_mass, "rd3": _rd3, "delay": _delayed}


def sweep(truth, *, seed=0, f_lo=0.5, f_hi=800.0, n=80, noise=NOISE, k=1.0):
    """A noisy sweep of a known model: ``(freq_hz, measured, true)``."""
    rng = np.random.default_rng(seed)
    f = np.logspace(np.log10(f_lo), np.log10(f_hi), n)
    s = 2j * np.pi * f
    true = truth(s) * k
    meas = true * (1 + noise * (rng.standard_normal(n) + 1j * rng.standard_normal(n)))
    return f, meas, true


def write_sweep(path, f, p):
    rows = [f"{float(a)!r},{float(b.real)!r},{float(b.imag)!r}\n" for a, b in zip(f, p)]
    path.write_text("freq_hz,re,im\n" + "".join(rows))
    return path


def _stable_minimum_phase(sys):
    return (np.all(np.real(ct.poles(sys)) < 0)
            and np.all(np.real(np.atleast_1d(ct.zeros(sys))) < 0))


@pytest.mark.parametrize("name", sorted(TRUTHS))
def test_nominal_fit_against_the_truth(name):
    f, meas, true = sweep(TRUTHS[name], seed=1)
    m = from_frd(name, ct.frd(meas, 2 * np.pi * f))
    res = fit.nominal(m)
    assert res.explained and _stable_minimum_phase(res.P)
    lo, hi = res.band_hz
    band = (f >= lo) & (f <= hi)
    w = 2 * np.pi * f[band]
    # against the noiseless truth (with the fitted delay): within the stated tolerance
    err = np.abs(qd.lti.freqresp(res.P, w) * np.exp(-1j * w * res.delay_s) / true[band] - 1)
    assert np.sqrt(np.mean(err ** 2)) <= res.tolerance, name
    assert err.max() <= 2 * res.tolerance, name
    if name == "two_mass":  # the trusted band stops at least a third below the 239 Hz
        # resonance (a third of the dip where |P| turns up into it, 163 Hz)
        assert 1500 / (2 * np.pi) / 6 <= hi <= 1500 / (2 * np.pi) / 3
        assert res.delay_s == 0.0 and (res.order, res.rel_degree) == (2, 2)
    if name == "rd3":
        assert (res.order, res.rel_degree) == (3, 3) and res.delay_s == 0.0
    if name == "delay":  # 1 ms (make_sweeps' truth)
        np.testing.assert_allclose(res.delay_s, 1e-3, rtol=0.05, atol=0)
        assert res.rel_degree == 2


@pytest.mark.parametrize("name", sorted(TRUTHS))
def test_the_reported_error_is_that_of_the_model_written(name, tmp_path, capsys):
    """Issue #28 item 2: the error a fit reports, in the file and on the screen, is
    ``|P_meas / P_n - 1|`` of the P_n the file holds, over every point of the band (the
    delay fitted beside it included, as Delta and W_MD hold it)."""
    f, meas, _ = sweep(TRUTHS[name], seed=4)
    src = write_sweep(tmp_path / "s.csv", f, meas)
    out = tmp_path / "axis.toml"
    assert main(["init", "--no-figures", str(out), "--from", str(src)]) == 0
    said = capsys.readouterr().out
    # --no-figures: the problem file alone (init's figure: the tests of `initialised`)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["axis.toml", "s.csv"]
    assert f"wrote {out}" in said and "_measured.png" not in said
    p = qd.load_problem(out)
    m = p.measurements[0]
    res = fit.nominal(m)
    lo, hi = res.band_hz
    band = (m.omega_rad_s >= 2 * np.pi * lo) & (m.omega_rad_s <= 2 * np.pi * hi)
    e = np.abs(m.response[band] / qd.lti.freqresp(p.plant, m.omega_rad_s[band]) - 1)
    rms, top = float(np.sqrt(np.mean(e ** 2))), float(e.max())
    first = res.errors[0]
    assert first["points"] == int(band.sum())
    np.testing.assert_allclose([first["rms"], first["max"]], [rms, top], rtol=1e-6, atol=0)
    text = out.read_text()
    assert f"rms {rms:.2%}, max {top:.2%} ({band.sum()} points)" in text
    assert f"|P_meas / P_n - 1| rms {rms:.2%}, max {top:.2%} over its {band.sum()}" in said
    if name == "delay":  # 1 ms beside P_n, not in it: the written error holds it (> 5%)
        assert res.delay_s > 0 and rms > 0.05 and "is not in P_n" in text


def _coherent_sweep(path, bad=(20, 40, 41), masked=(60,)):
    """The two-mass sweep with a coherence and a use column: ``bad`` points at coherence
    0.06 and 3x off (scatter), ``masked`` ones marked use = 0."""
    f, meas, _ = sweep(_two_mass, seed=7, k=1.1)
    coh, use = np.full(f.size, 0.95), np.ones(f.size)
    meas = meas.copy()
    coh[list(bad)], meas[list(bad)] = 0.06, 3.0 * meas[list(bad)]
    use[list(masked)] = 0
    rows = [f"{float(a)!r},{float(b.real)!r},{float(b.imag)!r},{float(c)!r},{int(u)}\n"
            for a, b, c, u in zip(f, meas, coh, use)]
    path.write_text("freq_hz,re,im,coherence,use\n" + "".join(rows))
    return f, meas


def test_low_coherence_and_masked_points_are_left_out_everywhere(tmp_path, capsys):
    """Issue #28 item 4: a coherence column (below 0.5 by default, min_coherence to set) and
    a use column leave points out of the measurement itself, so of the fit, W_MD and the
    conditions: the 3x scatter at coherence 0.06 no longer sets W_MD."""
    f, meas = _coherent_sweep(tmp_path / "coh.csv")
    out = tmp_path / "coh.toml"
    assert main(["init", "--no-figures", str(out), "--from", str(tmp_path / "coh.csv")]) == 0
    said = capsys.readouterr().out
    note = ("coh: 3 of coherence below 0.5 (min_coherence sets the floor) and 1 by its use "
            "column left out, everywhere (fit, W_MD, conditions); 76 points kept")
    assert note in said and note in out.read_text()
    p = qd.load_problem(out)
    m = p.measurements[0]
    assert m.omega_rad_s.size == 76 and m.excluded == {"use": 1, "coherence": 3,
                                                       "min_coherence": 0.5}
    gone = 2 * np.pi * f[[20, 40, 41, 60]]
    assert not np.any(np.isin(m.omega_rad_s, gone))
    # the cover holds every point kept, and not the scatter it left out
    delta = np.abs(meas[[20, 40, 41]] / qd.lti.freqresp(p.plant, gone[:3]) - 1)
    assert np.all(np.abs(qd.lti.freqresp(p.W_MD, gone[:3])) < delta)
    # min_coherence = 0 keeps them (the use column still masks its point)
    text = out.read_text().replace('file = "coh.csv"', 'file = "coh.csv"\nmin_coherence = 0')
    (tmp_path / "all.toml").write_text(text)
    assert qd.load_problem(tmp_path / "all.toml").measurements[0].omega_rad_s.size == 79


@pytest.mark.parametrize("column, value, table, message", [
    ("coherence", "1.5", "", "coherence must lie in [0, 1] at every point"),
    ("use", "2", "", "the use column must hold 0 or 1 at every point"),
    (None, None, "min_coherence = 2\n", "min_coherence must be a number from 0 to 1"),
    (None, None, "min_coherence = 1.0\n", "points kept (coherence, use), fewer than"),
])
def test_bad_coherence_and_use_columns_are_refused(tmp_path, column, value, table, message):
    _coherent_sweep(tmp_path / "s.csv")
    if column is not None:
        lines = (tmp_path / "s.csv").read_text().splitlines()
        i = lines[0].split(",").index(column)
        cells = lines[5].split(",")
        cells[i] = value
        lines[5] = ",".join(cells)
        (tmp_path / "s.csv").write_text("\n".join(lines) + "\n")
    text = ("[plant]\nnum = [50.0]\nden = [4e-5, 0.022, 1.0]\n"
            "[weights.W_PD]\nnum = [0.5, 100.0]\nden = [1.0, 1.0]\n"
            "[weights.W_MD]\nnum = [0.0016667, 0.5]\nden = [1.0]\n"
            f"[[measurements]]\nname = 's'\nfile = 's.csv'\n{table}")
    (tmp_path / "p.toml").write_text(text)
    with pytest.raises(ProblemError, match=re.escape(message)):
        qd.load_problem(tmp_path / "p.toml")


def test_an_integrating_plant_gets_its_integrator_and_an_invented_pole_is_named(tmp_path,
                                                                                capsys):
    """Issue #28 item 3: a current-to-position axis, 5000 / (s (s / 2 pi 40 + 1)) measured
    from 2 Hz: without --integrators the fit puts a pole far below the data, and init says
    so; with --integrators 1 P_n has its pole at the origin and its error is as small."""
    f = np.logspace(np.log10(2.0), np.log10(200.0), 60)
    s = 2j * np.pi * f
    rng = np.random.default_rng(2)
    meas = 5000.0 / (s * (s / (2 * np.pi * 40) + 1)) * (
        1 + 0.01 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
    src = write_sweep(tmp_path / "screw.csv", f, meas)
    assert main(["init", "--no-figures", str(tmp_path / "a.toml"), "--from", str(src)]) == 0
    said = capsys.readouterr().out
    assert "below the lowest measured frequency (2 Hz)" in said and \
        "--integrators k if the plant integrates" in (tmp_path / "a.toml").read_text()
    assert main(["init", "--no-figures", str(tmp_path / "b.toml"), "--from", str(src),
                 "--integrators", "1"]) == 0
    said = capsys.readouterr().out
    assert "below the lowest measured frequency" not in said
    p = qd.load_problem(tmp_path / "b.toml")
    poles = np.sort(np.abs(ct.poles(p.plant)))
    assert poles[0] == 0.0 and abs(poles[1] / (2 * np.pi * 40) - 1) < 0.05
    m = p.measurements[0]
    e = np.abs(m.response / qd.lti.freqresp(p.plant, m.omega_rad_s) - 1)
    assert np.sqrt(np.mean(e ** 2)) < 0.03  # the noise's size
    with pytest.raises(ProblemError, match="integrators must be an integer from 0 to 3"):
        fit.nominal(m, integrators=4)


def test_a_band_no_model_explains_gets_the_best_model_with_its_error(tmp_path, capsys):
    """Issue #28 item 3: 10% noise on the rigid body: no model explains the band within 5%;
    init writes the best (its stated shape error, the lowest order about as good) and says
    so, where it refused before; the library's nominal() still refuses unless asked."""
    f, meas, _ = sweep(_rigid, seed=3, noise=0.1)
    src = write_sweep(tmp_path / "noisy.csv", f, meas)
    m = from_frd("noisy", ct.frd(meas, 2 * np.pi * f))
    with pytest.raises(ProblemError, match="no model of up to 6 poles explains the data"):
        fit.nominal(m, band_hz=(0.5, 100.0))
    best = fit.nominal(m, band_hz=(0.5, 100.0), best_effort=True)
    assert not best.explained and best.shape_rms > 0.05 and best.order <= 6
    out = tmp_path / "noisy.toml"
    assert main(["init", "--no-figures", str(out), "--from", str(src), "--band-hz", "0.5",
                 "100"]) == 0
    said = capsys.readouterr().out
    line = (f"P_n does NOT explain the band within 5% rms (shape error {best.shape_rms:.2%}; "
            f"no model of up to 6 poles does): the best, {best.order} poles, is written")
    assert line in said
    assert f"shape error {best.shape_rms:.2%} rms" in out.read_text() and \
        "NOT within the tolerance" in out.read_text()
    assert qd.load_problem(out).plant is not None


def test_the_file_says_whether_its_weights_admit_a_dob(initialised, tmp_path, capsys):
    """Issue #28 item 5: the verdict written is eq. (35)'s certified infimum against 1; a
    bandwidth and a rejection asked for go into W_PD, and asking too much is named."""
    from qdesign.routes.nehari import lower_bound

    _, axis, paths = initialised
    lo = lower_bound(qd.load_problem(axis)).lo
    assert lo < 1 and f"admit eq. (35) down to {lo:.4g} <= 1" in axis.read_text()
    greedy = tmp_path / "greedy.toml"
    assert main(["init", "--no-figures", str(greedy), "--from", str(paths[0]), "--from",
                 str(paths[1]), "--controller", "0.001,0.05/0.02,0", "--dt-s", "0.0005",
                 "--bandwidth-hz", "200", "--rejection-db", "60"]) == 0
    said = capsys.readouterr().out
    p = qd.load_problem(greedy)
    lo = lower_bound(p).lo
    assert lo > 1
    line = f"admit no DOB: every Q has eq. (35) >= {lo:.4g} > 1 (certified)"
    assert line in greedy.read_text() and line in said
    # W_PD asks 60 dB below 200 Hz / 1000 and crosses 1 near 200 Hz
    w = 2 * np.pi * np.array([0.01, 200.0])
    mag = np.abs(qd.lti.freqresp(p.W_PD, w))
    np.testing.assert_allclose(mag[0], 1000.0, rtol=0.01, atol=0)
    assert 1.0 <= mag[1] <= 1.2
    d = qd.design_socp(p, continuous=True)  # and no design gets below the bound
    assert d.verified_gamma >= lo * (1 - 1e-9) and d.spec["verdict"] == "not_met"


def test_the_cover_says_how_tight_it_is_band_by_band_and_takes_a_safety_factor():
    """Issue #28 item 1: the tightness per band is max |W| / envelope over the points in it
    (recomputed here), the default order (4) is at least as tight as order 2, and a safety
    factor multiplies the weight and its margins exactly."""
    sweeps = [sweep(_two_mass, seed=s, k=k) for s, k in ((2, 1.1), (3, 0.95))]
    ms = [from_frd(f"s{i}", ct.frd(p, 2 * np.pi * f)) for i, (f, p, _) in enumerate(sweeps)]
    P_n = fit.nominal(ms).P
    bands = [(0.5, 40.0), (40.0, 800.0)]
    c4 = fit.cover(ms, P_n, bands_hz=bands)
    c2 = fit.cover(ms, P_n, 2, bands_hz=bands)
    assert fit.DEFAULT_COVER_ORDER == 4 and c4.tightness <= c2.tightness * (1 + 1e-3)
    w = np.sort(np.concatenate([m.omega_rad_s for m in ms]))
    d = np.concatenate([np.abs(m.response / qd.lti.freqresp(P_n, m.omega_rad_s) - 1)
                        for m in ms])[np.argsort(np.concatenate([m.omega_rad_s for m in ms]),
                                                 kind="stable")]
    env = fit._envelope(w, np.maximum(d, 1e-12))
    ratio = np.abs(qd.lti.freqresp(c4.W, w)) / env
    for b, got in zip(bands, c4.band_tightness):
        # the band's edges inclusive (to rounding: an edge is often a measured point)
        sel = (w >= 2 * np.pi * b[0] * (1 - 1e-12)) & (w <= 2 * np.pi * b[1] * (1 + 1e-12))
        assert got["points"] == int(sel.sum())
        np.testing.assert_allclose(got["tightness"], ratio[sel].max(), rtol=1e-9, atol=0)
    safe = fit.cover(ms, P_n, safety=1.5, bands_hz=bands)
    assert safe.safety == 1.5
    np.testing.assert_allclose(safe.tightness, 1.5 * c4.tightness, rtol=1e-9, atol=0)
    for k in c4.margin:
        np.testing.assert_allclose(safe.margin[k], 1.5 * c4.margin[k], rtol=1e-9, atol=0)
    with pytest.raises(ProblemError, match="safety factor must be a number from 1 to 10"):
        fit.cover(ms, P_n, safety=0.9)


def test_coherence_weights_the_fit():
    """Issue #28 item 4: points of coherence c scatter as sqrt(1 - c^2) / c; weighted by its
    inverse the fit of P_n lands closer to the truth than the unweighted one (rms relative
    error to the noiseless rigid body, mean over five sweeps: at least 20% closer), and the
    weights travel with the measurement (to_dict)."""
    from qdesign.problem.measurement import Measurement

    f = np.logspace(np.log10(0.5), 2.0, 80)
    true = _rigid(2j * np.pi * f)
    plain, weighted = [], []
    for seed in range(5):
        rng = np.random.default_rng(11 + seed)
        coh = np.where(rng.random(f.size) < 0.3, 0.6, 0.99)
        sd = np.sqrt(1 - coh ** 2) / coh * 0.05
        meas = true * (1 + sd * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
        for m, out in ((Measurement("a", 2 * np.pi * f, meas), plain),
                       (Measurement("a", 2 * np.pi * f, meas, coherence=coh), weighted)):
            P = fit.nominal(m, band_hz=(0.5, 100.0), order=2).P
            e = np.abs(qd.lti.freqresp(P, 2 * np.pi * f) / true - 1)
            out.append(float(np.sqrt(np.mean(e ** 2))))
    assert np.mean(weighted) <= 0.8 * np.mean(plain), (weighted, plain)
    d = Measurement("a", 2 * np.pi * f, meas, coherence=coh).to_dict()
    assert d["coherence"] == coh.tolist() and d["min_coherence"] == 0.0
    with pytest.raises(ProblemError, match="coherence must be one value in"):
        Measurement("a", 2 * np.pi * f, meas, coherence=coh[:-1])


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_ripple_of_the_noise_is_not_a_resonance(seed):
    """Issue #28 item 4: at 10% noise (0.9 dB of scatter) the rigid body's ripples stood out
    by 3-5 dB and were taken for the first resonance (init refused: 'too close to the lowest
    measured frequency'); the threshold now follows the sweep's own scatter, and the two-mass
    resonance at 239 Hz is still found through the same noise."""
    f, meas, _ = sweep(_rigid, seed=seed, noise=0.1)
    m = from_frd("rigid", ct.frd(meas, 2 * np.pi * f))
    true_db = np.std(20 * np.log10(np.abs(meas / _rigid(2j * np.pi * f))))
    np.testing.assert_allclose(fit.scatter_db(20 * np.log10(np.abs(meas))), true_db,
                               rtol=0.3, atol=0)
    assert fit.trusted_band_hz(m) == (f[0], f[-1])
    f, meas, _ = sweep(_two_mass, seed=seed, noise=0.1)
    lo, hi = fit.trusted_band_hz(from_frd("tm", ct.frd(meas, 2 * np.pi * f)))
    assert 1500 / (2 * np.pi) / 6 <= hi <= 1500 / (2 * np.pi) / 3


@pytest.mark.parametrize("name", sorted(TRUTHS))
def test_the_default_cover_is_within_a_stated_factor_of_the_true_errors(name):
    """Issue #28: against the noiseless truth (not the noisy data it was fitted to), the
    default cover of two noisy sweeps holds |P_true / P_n - 1| to within the noise (at least
    0.9 of it at every point) and is at most 2x the true errors' local envelope."""
    sweeps = [sweep(TRUTHS[name], seed=s, k=k) for s, k in ((7, 1.1), (8, 0.95))]
    ms = [from_frd(f"s{i}", ct.frd(p, 2 * np.pi * f)) for i, (f, p, _) in enumerate(sweeps)]
    P_n = fit.nominal(ms).P
    cov = fit.cover(ms, P_n)
    w = np.concatenate([2 * np.pi * f for f, _, _ in sweeps])
    true = np.concatenate([np.abs(t / qd.lti.freqresp(P_n, 2 * np.pi * f) - 1)
                           for f, _, t in sweeps])
    W = np.abs(qd.lti.freqresp(cov.W, w))
    assert np.min(W / true) >= 0.9, name
    idx = np.argsort(w, kind="stable")
    env = fit._envelope(w[idx], np.maximum(true[idx], 1e-12))
    assert np.max(W[idx] / env) <= 2.0, name


@pytest.mark.parametrize("name", sorted(TRUTHS))
@pytest.mark.parametrize("order", [1, 2, 4])
def test_cover_holds_at_every_point(name, order):
    sweeps = [sweep(TRUTHS[name], seed=s, k=k) for s, k in ((2, 1.1), (3, 0.95))]
    ms = [from_frd(f"s{i}", ct.frd(p, 2 * np.pi * f)) for i, (f, p, _) in enumerate(sweeps)]
    P_n = fit.nominal(ms).P
    cov = fit.cover(ms, P_n, order)
    assert cov.order <= order and _stable_minimum_phase(cov.W)
    for m in ms:  # recomputed here, not read from the cover
        delta = np.abs(m.response / qd.lti.freqresp(P_n, m.omega_rad_s) - 1)
        ratio = np.abs(qd.lti.freqresp(cov.W, m.omega_rad_s)) / delta
        assert ratio.min() >= 1.0 - 1e-12, (name, m.name)
        np.testing.assert_allclose(cov.margin[m.name], ratio.min(), rtol=1e-9, atol=0)
    assert 1.0 <= cov.tightness < 20.0


def test_a_higher_order_cover_is_never_looser():
    f, meas, _ = sweep(_two_mass, seed=4)
    m = from_frd("m", ct.frd(meas, 2 * np.pi * f))
    P_n = fit.nominal(m).P
    t = [fit.cover(m, P_n, k).tightness for k in (1, 2, 3, 4)]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(t, t[1:])), t
    assert t[1] < 0.5 * t[0]  # a resonance needs the complex pair of order 2


def test_the_envelope_is_the_local_maximum():
    """The sparse-table envelope equals its definition, the maximum over +-1/6 decade."""
    rng = np.random.default_rng(7)
    for n in (1, 2, 9, 777):
        w = np.sort(rng.uniform(1.0, 1e4, n))
        d = rng.random(n)
        lw = np.log10(w)
        ref = [d[np.abs(lw - x) <= fit.ENVELOPE_DECADES].max() for x in lw]
        np.testing.assert_array_equal(fit._envelope(w, d), ref)


def test_a_dense_sweep_is_covered_at_every_point_from_a_thinned_lp(monkeypatch):
    """Issue #30: a 100 000-point sweep ran past 120 s (an O(n^2) envelope, an LP row per
    point). Above COVER_THIN_ABOVE points the LP holds the largest error per 1/400 decade and
    the gain is set on every point: here at 3000 points with the threshold lowered to 500."""
    f, meas, _ = sweep(_two_mass, seed=8, n=3000)
    m = from_frd("dense", ct.frd(meas, 2 * np.pi * f))
    P_n = fit.nominal(m).P
    full = fit.cover(m, P_n, 2)
    monkeypatch.setattr(fit, "COVER_THIN_ABOVE", 500)
    thin = fit.cover(m, P_n, 2)
    delta = np.abs(m.response / qd.lti.freqresp(P_n, m.omega_rad_s) - 1)
    ratio = np.abs(qd.lti.freqresp(thin.W, m.omega_rad_s)) / delta
    assert ratio.min() >= 1.0 - 1e-12  # every one of the 3000 points, not only the LP's
    # about as tight as the LP on every point: 1.461 against 1.419 here (the level the
    # bisection's 1% steps land on differs with the rows; on the 100 000-point sweep of
    # issue #30 it was 1.35928 thinned against 1.35921 with 1500 points a decade)
    assert thin.tightness <= full.tightness * 1.05, (thin.tightness, full.tightness)


def test_cover_includes_extra_plants():
    f, meas, _ = sweep(_rigid, seed=5)
    m = from_frd("m", ct.frd(meas, 2 * np.pi * f))
    P_n = fit.nominal(m).P
    hot = ct.tf([40.0], [5e-5, 0.025, 1.0])
    cov = fit.cover(m, P_n, 2, plants=[hot])
    grid = np.logspace(np.log10(2 * np.pi * f[0]), np.log10(2 * np.pi * f[-1]), 200)
    delta = np.abs(qd.lti.freqresp(hot, grid) / qd.lti.freqresp(P_n, grid) - 1)
    assert np.min(np.abs(qd.lti.freqresp(cov.W, grid)) / delta) >= 1.0 - 1e-12


def test_suggest_weights_follows_the_crossover():
    P_n = ct.tf([50.0], [4e-5, 0.022, 1.0])
    C = ct.tf([0.001, 0.05], [0.02, 0.0])  # crossover about 125 rad/s (the template's)
    W_MD = ct.tf([1 / 3000, 0.05], [1.0])  # reaches 1 at about 57000 rad/s
    out = fit.suggest_weights(P_n, W_MD, controller=C, band_hz=(0.5, 800))
    wc = ct.stability_margins(P_n * C)[4]  # python-control's gain crossover
    np.testing.assert_allclose(out["bandwidth_rad_s"], wc, rtol=1e-6, atol=0)
    W_PD = out["W_PD"]
    np.testing.assert_allclose(abs(qd.lti.freqresp(W_PD, np.array([0.0]))[0]), 100.0,
                               rtol=1e-12, atol=0)  # 40 dB of rejection asked
    np.testing.assert_allclose(abs(qd.lti.freqresp(W_PD, np.array([1e9]))[0]), 0.5,
                               rtol=1e-6, atol=0)
    # |W_PD| crosses 1 near the bandwidth (within the first-order corner's factor 2)
    assert 0.5 * wc < fit._crossing(W_PD, 1e-2, 1e6) < 2 * wc


@pytest.mark.parametrize("kwargs, message", [
    ({"order": 0}, "order must be an integer from 1 to 6"),
    ({"order": 2, "rel_degree": 3}, "rel_degree 3 exceeds order 2"),
    ({"band_hz": (100.0, 10.0)}, "two increasing positive frequencies"),
    ({"band_hz": (700.0, 710.0)}, "a model needs at least 4"),
    ({"tolerance": 2.0}, "tolerance must be in (0, 1)"),
    ({"max_order": 1, "delay": False}, "no model of up to 1 poles explains the data"),
])
def test_nominal_refuses_bad_arguments(kwargs, message):
    f, meas, _ = sweep(_rd3, seed=6)
    m = from_frd("m", ct.frd(meas, 2 * np.pi * f))
    with pytest.raises(ProblemError, match=message.replace("(", r"\(").replace(")", r"\)")):
        fit.nominal(m, **kwargs)


def test_fit_refuses_what_is_not_data():
    with pytest.raises(ProblemError, match="give a qdesign Measurement"):
        fit.nominal([1, 2, 3])
    with pytest.raises(ProblemError, match="order must be an integer from 1 to 6"):
        fit.cover(from_frd("m", ct.frd(np.ones(10), np.logspace(0, 2, 10))),
                  ct.tf([1], [1, 1]), 7)


@pytest.fixture(scope="module")
def initialised(tmp_path_factory):
    """Two noisy sweeps of the two-mass drive, init --from both, with a PI controller."""
    d = tmp_path_factory.mktemp("init")
    paths = []
    for seed, k, nm in ((7, 1.1, "cw.csv"), (8, 0.95, "ccw.csv")):
        f, meas, _ = sweep(_two_mass, seed=seed, k=k)
        paths.append(write_sweep(d / nm, f, meas))
    axis = d / "axis.toml"
    rc = main(["init", str(axis), "--from", str(paths[0]), "--from", str(paths[1]),
               "--controller", "0.001,0.05/0.02,0", "--dt-s", "0.0005"])
    assert rc == 0
    return d, axis, paths


def test_init_from_writes_a_problem_that_designs_compares_and_exports(initialised, capsys):
    d, axis, paths = initialised
    text = axis.read_text()
    p = qd.load_problem(axis)
    assert [m.name for m in p.measurements] == ["cw", "ccw"] and p.loop.dt_s == 0.0005
    assert "rms" in text and "smallest |W_MD| / |Delta| per sweep" in text
    # the covering holds in the file as written (coefficients read back exactly)
    for m in p.measurements:
        delta = np.abs(m.response / qd.lti.freqresp(p.plant, m.omega_rad_s) - 1)
        assert np.min(np.abs(qd.lti.freqresp(p.W_MD, m.omega_rad_s)) / delta) >= 1 - 1e-12
    assert (d / "axis_measured.png").stat().st_size > 0
    assert main(["design", str(axis), "--json", str(d / "q.json")]) == 0
    q = json.loads((d / "q.json").read_text())
    assert q["status"] == "optimal" and all(q["constraints"][f"rs:{n}"] <= 1
                                            for n in ("cw", "ccw"))
    # issue #28: the default design of the written file meets its weights where the truth
    # allows it (the two-mass axis with a PI: certified eq. (35) 0.6 here)
    assert q["verified_gamma"] <= 1.0 and q["spec"]["verdict"] in ("met", "no_margin")
    # compare's plumbing on the written file, its default route (every route one by one:
    # tests/test_compare.py)
    assert main(["compare", str(axis), "--out", str(d / "cmp"), "--mc-samples", "5",
                 "--no-sim", "--routes", "socp"]) == 0
    assert (d / "cmp" / "measured.png").stat().st_size > 0
    assert main(["export", str(d / "q.json"), "--out", str(d / "exp")]) == 0


def test_measured_figure_data_is_the_problem_data(initialised):
    from qdesign.harness.plots import measured_data, q_bounds_data

    _, axis, _ = initialised
    p = qd.load_problem(axis)
    data = measured_data(p)
    for m in p.measurements:
        f, delta = data["delta"][m.name]
        np.testing.assert_allclose(f, m.freq_hz, rtol=0, atol=0)
        np.testing.assert_allclose(
            delta, np.abs(m.response / qd.lti.freqresp(p.plant, m.omega_rad_s) - 1),
            rtol=1e-12, atol=0)
    # the weight beyond the data: a decade below, and up to the loop's Nyquist (2 kHz here)
    (f_lo, m_lo), (f_hi, m_hi) = data["w_md_beyond"]
    f0 = min(m.freq_hz[0] for m in p.measurements)
    f1 = max(m.freq_hz[-1] for m in p.measurements)
    np.testing.assert_allclose([f_lo[0], f_lo[-1], f_hi[0], f_hi[-1]],
                               [f0 / 10, f0, f1, 0.5 / p.loop_dt_s], rtol=1e-9, atol=0)
    np.testing.assert_allclose(m_hi, np.abs(qd.lti.freqresp(p.W_MD, 2 * np.pi * f_hi)),
                               rtol=1e-12, atol=0)
    d = qd.design_socp(p, order=12)
    sg = q_bounds_data(p, [d])["small_gain"]
    for m in p.measurements:  # 1/|Delta| on the |Q| panel: the small-gain bound
        np.testing.assert_allclose(10 ** (sg[m.name][1] / 20) * data["delta"][m.name][1],
                                   1.0, rtol=1e-9, atol=0)


@pytest.mark.parametrize("args, message", [
    (["--order", "2"], "--order needs --from SWEEP.csv"),
    (["--from", "{missing}"], "does not exist or is not a file"),
    (["--from", "{cw}", "--controller", "1,2"], "give NUM/DEN"),
    (["--from", "{cw}", "--controller", "1,x/1,0"], "its numerator is not a list of numbers"),
    (["--from", "{cw}", "--band-hz", "700", "710"], "a model needs at least 4"),
    (["--from", "{cw}", "--order", "9"], "argument --order: must lie in [1, 6], got 9"),
    (["--cover-order", "3"], "--cover-order needs --from SWEEP.csv"),
    (["--bandwidth-hz", "30"], "--bandwidth-hz needs --from SWEEP.csv"),
    (["--integrators", "1"], "--integrators needs --from SWEEP.csv"),
    (["--from", "{cw}", "--integrators", "4"], "argument --integrators: must lie in [1, 3]"),
    (["--from", "{cw}", "--rejection-db", "0"], "a rejection in dB must be a finite number"),
    (["--from", "{cw}", "--rejection-db", "200"], "a rejection in dB must be a finite number"),
    (["--from", "{cw}", "--bandwidth-hz", "-3"], "must be a finite number in (0"),
    (["--cover-safety", "2"], "--cover-safety needs --from SWEEP.csv"),
    (["--no-figures"], "--no-figures needs --from SWEEP.csv"),
    (["--from", "{cw}", "--cover-safety", "0.5"], "a safety factor below 1 would not cover"),
    (["--from", "{cw}", "--cover-safety", "20"], "a safety factor must be a finite number"),
    (["--from", "{cw}", "--cover-safety", "nan"], "a safety factor must be a finite number"),
])
def test_init_from_bad_input_exit_2_nothing_written(initialised, tmp_path, capsys, args,
                                                     message):
    _, _, paths = initialised
    out = tmp_path / "new.toml"
    args = [a.format(cw=paths[0], missing=tmp_path / "none.csv") for a in args]
    assert main(["init", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) <= 2
    assert not out.exists() and not list(tmp_path.iterdir())


def test_init_from_refuses_to_overwrite(initialised, capsys):
    _, axis, paths = initialised
    before = axis.read_text()
    assert main(["init", str(axis), "--from", str(paths[0])]) == 2
    assert "exists; pass --force" in capsys.readouterr().err and axis.read_text() == before
    assert main(["init", str(paths[0].with_suffix(".toml")), "--from",
                 str(paths[0].with_suffix(".toml"))]) == 2  # not a sweep: nothing written


def test_init_from_into_a_directory_that_does_not_exist_yet(initialised, tmp_path):
    _, _, paths = initialised
    out = tmp_path / "new" / "deeper" / "axis.toml"
    assert main(["init", str(out), "--from", str(paths[0])]) == 0
    p = qd.load_problem(out)  # the sweep found from where the file is
    assert [m.name for m in p.measurements] == ["cw"]
    assert (out.parent / "axis_measured.png").exists()


@pytest.mark.parametrize("order", [2, 3])
def test_a_failed_spectral_factor_does_not_trap_the_cover(monkeypatch, order):
    """Issue #28: a grid-feasible level whose spectral factor failed the check off the grid
    was taken as infeasible, so the search only moved up from it (a cover 556x the envelope
    on a motor bench). Here the factor fails once, at the first feasible level more than
    twice the tightest: the cover must stay as tight as without the failure."""
    f, meas, _ = sweep(_two_mass, seed=4)
    m = from_frd("m", ct.frd(meas, 2 * np.pi * f))
    P_n = fit.nominal(m).P
    lp, real = fit._cover_lp, fit._realise
    levels, tightest = {}, {}

    def recording_lp(w, d, env, k, level, ext):
        sol = lp(w, d, env, k, level, ext)
        if sol is not None:
            levels[id(sol[0])] = (k, level)
            tightest[k] = min(tightest.get(k, np.inf), level)
        return sol

    monkeypatch.setattr(fit, "_cover_lp", recording_lp)
    clean = fit.cover(m, P_n, order)
    failed = set()

    def flaky(*args, **kwargs):
        k, level = levels[id(args[0])]
        if k not in failed and level > 2.0 * tightest[k]:
            failed.add(k)
            return None
        return real(*args, **kwargs)

    monkeypatch.setattr(fit, "_realise", flaky)
    again = fit.cover(m, P_n, order)
    np.testing.assert_allclose(again.tightness, clean.tightness, rtol=1e-9, atol=0)
    assert again.margin["m"] >= 1.0 - 1e-12
