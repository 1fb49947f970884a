"""The certified design: what a number means and what a design is.

Exact H-infinity norms and rigorous bounds off the grid (:mod:`~qdesign.certified.verify`,
:mod:`~qdesign.certified.bound_discrete`), statuses computed from the numbers they judge
(:mod:`~qdesign.certified.status`), the specification's verdicts (:mod:`~qdesign.certified.spec`)
and the design record every route returns (:mod:`~qdesign.certified.result`,
:mod:`~qdesign.certified.records`).
"""
