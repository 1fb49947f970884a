"""The sampled-data loop of any problem: its own plant, controller, DOB, ZOH and delays.

The plant (and the sensor, and the disturbance generator) is continuous and linear, the
controller and the DOB run at the sample time ``dt``, commands are held (ZOH) and applied
``computation_delay_samples + extra_delay_samples`` samples after they are computed.
Everything is linear, so the simulation is exact at the samples: the plant, sensor and a
sinusoid or step generator are sampled together by the matrix exponential, and the whole
loop becomes one discrete system iterated sample by sample. A run is measured and recorded as
every simulated loop's is (:mod:`qdesign.sim.record`), beside its linear prediction, computed
apart (:mod:`qdesign.sim.prediction`), that the tests hold the simulation to (0.1 dB).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import ProblemError, SimulationDiverged
from ..core.heavy import ct, sla
from .jit import jit
from .prediction import predicted_quantity
from .record import QUANTITIES, Disturbance, Run, measure

__all__ = ["SampledLoop", "build_loop", "MAX_SAMPLES"]

# Longest run, in samples (memory and time stay small on a laptop)
MAX_SAMPLES = 5_000_000
_GROWTH = 1e8  # an output this many times the disturbance amplitude means divergence


def _generator(d: Disturbance):
    if d.kind == "sine":
        w = 2 * np.pi * d.freq_hz
        return np.array([[0.0, w], [-w, 0.0]]), np.array([0.0, 1.0])  # [sin, cos]
    return np.zeros((1, 1)), np.array([1.0])


def _zoh(A, B, T):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


@dataclass
class SampledLoop:
    """A plant, sensor and controller closed at one sample time with a delay.

    Attributes
    ----------
    plant : control.StateSpace
        The true plant (continuous).
    sensor : control.StateSpace or None
        From the plant output to the measurement (continuous).
    K : control.StateSpace
        Discrete controller from measurement to command, ``u = K y_m`` (DOB included).
    dt : float
    delay : int
        Samples from computing a command to applying it.
    noise_rms : float
        White measurement noise per sample.
    controller, plant_name : str
        Labels.
    """

    plant: ct.StateSpace
    sensor: ct.StateSpace | None
    K: ct.StateSpace
    dt: float
    delay: int
    noise_rms: float = 0.0
    controller: str = "C"
    plant_name: str = "nominal"

    def augmented(self, dist: Disturbance | None):
        """Continuous plant + sensor (+ generator) and its exact sampling."""
        P = ct.ss(self.plant)
        S = ct.ss(self.sensor) if self.sensor is not None else ct.ss([], [], [], [[1.0]])
        Ag, g0 = (np.zeros((0, 0)), np.zeros(0)) if dist is None else _generator(dist)
        ng, n_p, n_s = Ag.shape[0], P.nstates, S.nstates
        E = np.zeros((1, ng))
        if ng:
            E[0, 0] = dist.amplitude
        E_in = E if (dist is not None and dist.at == "input") else np.zeros((1, ng))
        E_out = E if (dist is not None and dist.at == "output") else np.zeros((1, ng))
        Cy_g = P.D @ E_in + E_out
        A = np.block([[P.A, np.zeros((n_p, n_s)), P.B @ E_in],
                      [S.B @ P.C, S.A, S.B @ Cy_g],
                      [np.zeros((ng, n_p + n_s)), Ag]])
        B = np.vstack([P.B, S.B @ P.D, np.zeros((ng, 1))])
        Cy = np.hstack([P.C, np.zeros((1, n_s)), Cy_g])
        Cm = np.hstack([S.D @ P.C, S.C, S.D @ Cy_g])
        Phi, Gam = _zoh(A, B, self.dt)
        x0 = np.concatenate([np.zeros(n_p + n_s), g0])
        return Phi, Gam, Cy, P.D.copy(), Cm, S.D @ P.D, x0, ng

    def closed_loop(self, dist: Disturbance | None = None):
        """The closed loop at the samples.

        ``x+ = A x + B_n n``, ``y = C_y x + D_y n``, ``u = C_u x + D_u n`` (n the measurement
        noise), returned as ``(A, B_n, C_y, D_y, C_u, D_u, x0, n_generator)``.
        """
        Phi, Gam, Cy, Dy, Cm, Dm, xa0, ng = self.augmented(dist)
        K = ct.ss(self.K)
        na, nk, d = Phi.shape[0], K.nstates, self.delay
        if d == 0 and abs(Dm[0, 0]) > 0:
            raise ProblemError("the loop has no delay and a plant with feedthrough: the "
                               "measurement would depend on the command of the same sample")
        n = na + d + nk
        A = np.zeros((n, n))
        Bn = np.zeros((n, 1))
        Cyo = np.zeros((1, n))
        Cu = np.zeros((1, n))
        ia, ik = slice(0, na), slice(na + d, n)
        # u_k = Ck xk + Dk y_m; y_m = Cm xa + Dm u_app + noise
        Dk, Ck = float(K.D[0, 0]), K.C
        if d:
            last = na + d - 1
            ym_x = np.zeros((1, n))
            ym_x[0, ia] = Cm
            ym_x[0, last] += Dm[0, 0]
            Cu[0, ik] = Ck
            Cu[0] += Dk * ym_x[0]
            A[ia, ia] = Phi
            A[ia, last] = Gam[:, 0]
            A[na, :] = Cu[0]
            Bn[na, 0] = Dk
            for j in range(1, d):
                A[na + j, na + j - 1] = 1.0
            A[ik, :] = K.B @ ym_x
            A[ik, ik] += K.A
            Bn[ik, 0] = K.B[:, 0]
            Cyo[0, ia] = Cy
            Cyo[0, last] += Dy[0, 0]
        else:
            ym_x = np.zeros((1, n))
            ym_x[0, ia] = Cm
            Cu[0, ik] = Ck
            Cu[0] += Dk * ym_x[0]
            A[ia, :] = Gam @ Cu
            A[ia, ia] += Phi
            Bn[ia, 0] = Gam[:, 0] * Dk
            A[ik, :] = K.B @ ym_x
            A[ik, ik] += K.A
            Bn[ik, 0] = K.B[:, 0]
            Cyo[0] = Cy @ np.eye(na, n) + Dy[0, 0] * Cu[0]
        x0 = np.zeros(n)
        x0[ia] = xa0
        dyn = Dy[0, 0] * Dk if d == 0 else 0.0
        return A, Bn, Cyo, dyn, Cu, Dk, x0, ng

    def spectral_radius(self) -> float:
        """The largest modulus of the closed loop's eigenvalues (below 1: stable)."""
        A = self.closed_loop(None)[0]
        return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0

    def simulate(self, dist: Disturbance, *, settle_s: float | None = None,
                 duration_s: float | None = None, seed: int = 0) -> Run:
        """Simulate the loop with the disturbance from rest; fit the steady state.

        Raises
        ------
        SimulationDiverged
            If the closed loop is unstable (its spectral radius, and the time at which the
            output passes ``1e8`` times the disturbance amplitude, are in the message).
        ProblemError
            If the run would need more than :data:`MAX_SAMPLES` samples.
        """
        rho = self.spectral_radius()
        settle, duration = self._timing(dist, rho, settle_s, duration_s)
        n_steps = int(round(duration / self.dt))
        if n_steps > MAX_SAMPLES:
            raise ProblemError(f"{dist.label}: the run needs {n_steps} samples at dt = "
                               f"{self.dt:g} s (more than {MAX_SAMPLES}); raise the frequency "
                               "or the sample time")
        A, Bn, Cy, dyn, Cu, dun, x, _ = self.closed_loop(dist)
        rng = np.random.default_rng(seed)
        noise = rng.standard_normal(n_steps) * self.noise_rms if self.noise_rms > 0 else \
            np.zeros(n_steps)
        limit = _GROWTH * max(dist.amplitude, 1e-300)
        y, u, k_div = _iterate(np.ascontiguousarray(A), np.ascontiguousarray(Bn[:, 0]),
                               np.ascontiguousarray(Cy[0]), float(dyn),
                               np.ascontiguousarray(Cu[0]), float(dun), x.copy(), noise, limit)
        if k_div >= 0:
            raise SimulationDiverged(
                f"the {self.controller} loop on plant {self.plant_name} diverged at t = "
                f"{k_div * self.dt:.4g} s ({dist.label}; closed-loop spectral radius "
                f"{rho:.6g})", t_s=k_div * self.dt, loop=f"{self.controller}/{self.plant_name}")
        if rho >= 1.0:
            raise SimulationDiverged(
                f"the {self.controller} loop on plant {self.plant_name} is unstable (closed-"
                f"loop spectral radius {rho:.6g} >= 1 with {self.delay} samples of delay)",
                t_s=n_steps * self.dt, loop=f"{self.controller}/{self.plant_name}")
        t = np.arange(n_steps) * self.dt
        d = dist.amplitude * (np.sin(2 * np.pi * dist.freq_hz * t) if dist.kind == "sine"
                              else np.ones(n_steps))
        value, rms, peak, info = measure(t, y, dist, settle)
        info.update(spectral_radius=rho, samples=n_steps)
        return Run(self.controller, self.plant_name, dist, t, y, u, d, QUANTITIES[dist.kind],
                   value, predicted_quantity(self, dist), rms, peak, float(settle), info=info)

    def _timing(self, dist, rho, settle_s, duration_s):
        """Settling and recording time of one run.

        Settle until the slowest closed-loop mode has decayed 1e-6 (at most 20 s more than the
        two periods: slow modes of a Q's basis poles carry next to nothing), then four periods.
        """
        tau = -self.dt / math.log(rho) if 0 < rho < 1 else 0.0
        base = 2.0 + (2.0 / dist.freq_hz if dist.kind == "sine" else 0.0)
        settle = max(base, min(14.0 * tau, base + 20.0)) if settle_s is None else settle_s
        span = max(4.0 / dist.freq_hz, 2.0) if dist.kind == "sine" else max(2.0, 4 * tau)
        duration = settle + span if duration_s is None else duration_s
        if not 0 <= settle < duration:
            raise ProblemError("need 0 <= settle_s < duration_s")
        return settle, duration


@jit
def _iterate(A, bn, cy, dyn, cu, dun, x, noise, limit):
    """``x+ = A x + b n``, ``y = c_y x + d_y n``, ``u = c_u x + d_u n`` (compiled)."""
    n_steps = noise.size
    y = np.empty(n_steps)
    u = np.empty(n_steps)
    for k in range(n_steps):
        nk = noise[k]
        yk = np.dot(cy, x) + dyn * nk
        y[k], u[k] = yk, np.dot(cu, x) + dun * nk
        if not abs(yk) < limit:
            return y, u, k
        x = np.dot(A, x) + bn * nk  # BLAS gemv
    return y, u, -1


def build_loop(problem, controller, *, plant=None, plant_name: str = "nominal",
               extra_delay_samples: int | None = None, dt: float | None = None) -> SampledLoop:
    """The sampled loop of ``problem`` with a :class:`qdesign.sim.controllers.Controller`.

    ``plant`` replaces the true plant (a ``[[plants]]`` entry or a Monte Carlo sample); the
    DOB inside the controller stays on the nominal ``P_n``.
    """
    T = dt or problem.dt_s
    loop = problem.loop
    d = loop.computation_delay_samples + (loop.extra_delay_samples if extra_delay_samples
                                          is None else extra_delay_samples)
    sensor = None
    if loop.sensor is not None:
        sensor = ct.ss(ct.tf(loop.sensor.num, loop.sensor.den))
    P = ct.ss(problem.plant if plant is None else plant)
    return SampledLoop(P, sensor, controller.as_lti(T), T, d, loop.sensor_noise_rms,
                       controller.name, plant_name)
