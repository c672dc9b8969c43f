"""Named constants with units: reaches, margins and tolerances, each defined once.

Every default that more than one module needs lives here; options dataclasses take
their defaults from these names, so a default is changed in one place.
"""

from __future__ import annotations

__all__ = [
    "BROAD_PHASE_REACH",
    "CLEARANCE_MARGIN",
    "GEOMETRIC_MARGIN",
    "GOAL_TOLERANCE",
    "CONFINED_REACH",
    "FINEST_SURFACE_COVER",
    "FAR_PIECE",
    "PLANNERS",
    "MAX_COORDINATE",
    "MAX_LINK_SIZE",
    "MIN_LINK_SIZE",
]

#: Broad-phase reach [m]: an obstacle gets 3DSE clearance rows (or is tested) for a corner
#: when it comes within this distance, plus the link radius, of the corner's samples.
BROAD_PHASE_REACH = 0.12

#: Clearance kept between every 3DSE (or link) and every obstacle by the optimisers and
#: the optimisation IK [m].
CLEARANCE_MARGIN = 0.003

#: Clearance the paper's Algorithm 1 (``geometric``) requires [m]. Smaller than
#: :data:`CLEARANCE_MARGIN`: its node updates are a discrete search (rotation steps of
#: ``delta_theta``), which clears tight gaps less often with a wider margin; the
#: certifier, not the margin, decides success for every method.
GEOMETRIC_MARGIN = 0.002

#: Accepted tip error at a traverse's goal [m] (a problem's ``goal_tolerance`` default).
GOAL_TOLERANCE = 0.005

#: Joints whose centres come within this of a (link-radius grown) obstacle other than the
#: scanned one form the confined region of a scan (eq. (16)) [m].
CONFINED_REACH = 0.1

#: Mesh surfaces are refined until every triangle's cover radius is at most this [m]
#: (the finest resolution of the smooth-form 3DSE clearance of meshes).
FINEST_SURFACE_COVER = 0.002

#: Value of a switched-off clearance piece [m]: far above any clearance that matters, so
#: it never binds a soft minimum.
FAR_PIECE = 1.0

#: OMPL planners a tip reference can be planned with (``[task.reference] planner`` and the
#: ``planner`` option of the methods that plan one), the default first.
PLANNERS = ("rrtconnect", "rrt", "rrtstar", "prm", "bitstar")

#: Largest coordinate, size or length a problem file may give [m]: a confined-space scene
#: is metres across, and far larger numbers only overflow the geometry (1e308 squared).
MAX_COORDINATE = 1000.0

#: Largest link length ``L_D`` or link radius ``d_w`` the geometry accepts [m]: the arms
#: this toolbox plans for have links of centimetres to decimetres.
MAX_LINK_SIZE = 10.0

#: Smallest non-zero link length or radius the geometry accepts [m] (0.1 mm).
MIN_LINK_SIZE = 1e-4
