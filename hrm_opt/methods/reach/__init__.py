"""Reach methods: with the base where it is, bring the tip to each of a list of targets.

``nlp``, ``qp`` and ``heuristic`` for ``kind = "reach"`` problems reuse the scan point
solvers (:mod:`hrm_opt.methods.scan`) through the shared point loop
(:func:`hrm_opt.methods.scan.runner.solve_points`); :mod:`.runner` screens, solves and
certifies every target (:func:`hrm_opt.certify.certify_reach`) and :mod:`.methods`
registers the three methods.
"""
