"""Scan methods: with the base fixed, the tip follows a scan path over a blade.

``heuristic`` is the paper's serpentine IK (eq. (15)) with regional limits (eq. (16));
``nlp`` and ``qp`` are optimisation IKs (:mod:`.ik`). :mod:`.runner` solves a whole scan
point by point and certifies it.
"""
