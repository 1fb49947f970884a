"""The loop that runs: a design judged in the sampled loop, and the filter that ships.

Margins of the sampled loop (:mod:`~qdesign.loop.margins`), disk-margin specifications over
the plants and measurements (:mod:`~qdesign.loop.diskspec`), time-domain specifications
(:mod:`~qdesign.loop.timespec`), the loop check every route's design goes through
(:mod:`~qdesign.loop.loopcheck`), saved designs (:mod:`~qdesign.loop.saved`) and export of the
certified sections (:mod:`~qdesign.loop.export`).
"""
