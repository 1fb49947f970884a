"""Foundations every layer shares: numerics with no notion of a problem file.

LTI helpers and frequency responses (:mod:`~qdesign.core.lti`), frequency grids
(:mod:`~qdesign.core.grid`), second-order cones (:mod:`~qdesign.core.cone`), filters in z and
their sections (:mod:`~qdesign.core.discrete`), balanced reduction (:mod:`~qdesign.core.reduce`),
the DOB's loop algebra (:mod:`~qdesign.core.dob`), certificate types
(:mod:`~qdesign.core.certificate`), options, threads and workers, the typed errors
(:mod:`~qdesign.core.errors`), and the one door to the heavy third-party packages
(:mod:`~qdesign.core.heavy`).
"""
