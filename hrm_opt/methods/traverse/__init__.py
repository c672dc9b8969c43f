"""Traverse methods: bring the tip to the goal through the confined space.

``inflation`` and ``pipeline`` are the paper's baselines, ``geometric`` its Algorithm 1,
``nlp`` and ``sqp`` solve the path problem of :mod:`.path_problem` (the 3DSE clearance as
smooth inequalities) with IPOPT and with a trust-region SQP over qpsolvers.
"""
