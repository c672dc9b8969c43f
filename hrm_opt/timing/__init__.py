"""Time parametrisation with toppra under joint, platform and cable-drive limits.

Imports: everything below :mod:`hrm_opt.methods` (robot, geometry, problem, certify).
"""

from hrm_opt.timing.parametrize import TimedTrajectory, TimingOptions, time_parametrize

__all__ = ["TimedTrajectory", "TimingOptions", "time_parametrize"]
