"""The harness on top of the routes: comparison, simulation, reports, sweeps.

``compare`` (:mod:`~qdesign.harness.comparison`) designs every route on a problem and judges
them on every plant (:mod:`~qdesign.harness.loopplants`) and in the time domain
(:mod:`~qdesign.harness.simulation`, :mod:`~qdesign.harness.runs`); figures
(:mod:`~qdesign.harness.plots`), report.md (:mod:`~qdesign.harness.report`), Monte Carlo
(:mod:`~qdesign.harness.montecarlo`), sweeps (:mod:`~qdesign.harness.sweep`), the paper's
reproduction (:mod:`~qdesign.harness.repro`) and ``init --from``
(:mod:`~qdesign.harness.fromsweep`).
"""
