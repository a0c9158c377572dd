"""The constants that turn the study's measurements into words.

Fixed once from what the paper's words mean, for the scales of its examples; never
tuned to make a claim hold. Every signal of the study is of order 1: x(0) = [0.5, -0.5]
and [0.8, -2, 1], |r| <= 1, d of amplitude ~1.5 (Example 1) and ~3.5 (Chua-Hartley).
A leaf module: the runs, metrics, verdicts, figures and the README read it.
"""

from __future__ import annotations

# "-> 0": a signal has reached 0 when it stays within 0.1 % of that order-1 scale over the
# whole last quarter of the horizon (absolute; z_i, x_i are all of order 1 at the start).
ZERO_TOL = 1e-3
# "a small region near 0" (the arctan variant): not reaching 0, but staying within 10 % of
# the order-1 scale (the reference amplitude is 1).
BAND_MAX = 0.1
# "smooth" vs "chatters", on the total variation of u per second over the last quarter.
# The loop follows signals of at most 1 rad/s (d = sin t + cos t, r = sin 0.5 t); a sinusoid
# of amplitude A at w rad/s varies by 2 A w / pi per second, so 10 per second covers a
# smooth u of amplitude 15 at 1 rad/s. A control that switches by Delta at every step of
# h = 0.01 varies by 100 Delta per second. Above this threshold u chatters.
SMOOTH_TV = 10.0
# "unstable": the uncontrolled state leaves the ball 100 times the size of its initial state.
UNSTABLE_GROWTH = 100.0
# "bounded" (chaos check): the Chua-Hartley attractor lives in |x| < ~10; 1e3 is far outside.
BOUNDED_MAX = 1e3
# "chaotic": two uncontrolled runs CHAOS_DELTA apart separate to the size of the attractor
# (at least CHAOS_SEPARATION, an amplification of 1e7) within the horizon while both stay
# bounded: sensitive dependence on initial conditions. A stable equilibrium or a limit
# cycle does not amplify a perturbation by 1e7.
CHAOS_DELTA = 1e-8
CHAOS_SEPARATION = 0.1
# rho_{i-1} = CR_{i-1} - D^a alpha_{i-1} is only as good as the L1 value of D^a alpha_{i-1}:
# over a window it is reported when the L1 error estimate there is at most 10 % of sup |rho|
# (one significant digit), else "not resolved".
RHO_RESOLVED = 0.1

# The goals of the deployable design (the numbers, not the paper's claims): over the last
# quarter of a 40 s run TV(u)/s at most GOAL_TV and max |z1| at most GOAL_Z1; over the long runs no
# divergence and D_hat within [0, D_max].
GOAL_TV = 2.0
GOAL_Z1 = 0.02

THRESHOLDS = {     # for the README and metrics.json: name -> (value, what it decides)
    "ZERO_TOL": (ZERO_TOL, "a signal '-> 0' when its max |.| over the last quarter is at most this"),
    "BAND_MAX": (BAND_MAX, "a 'small region near 0': max |z1| over the last quarter above ZERO_TOL and at most this"),
    "SMOOTH_TV": (SMOOTH_TV, "u is 'smooth' when its total variation per second over the last quarter is at "
                             "most this, else it 'chatters'"),
    "UNSTABLE_GROWTH": (UNSTABLE_GROWTH, "'unstable': max_t |x(t)| / |x(0)| at least this"),
    "BOUNDED_MAX": (BOUNDED_MAX, "'bounded' in the chaos check: max_t |x(t)| at most this"),
    "CHAOS_DELTA": (CHAOS_DELTA, "initial separation of the two uncontrolled Chua-Hartley runs (on x1)"),
    "CHAOS_SEPARATION": (CHAOS_SEPARATION, "'chaotic': the two runs separate to at least this, both bounded"),
    "GOAL_TV": (GOAL_TV, "deployable goal: TV(u)/s over the last quarter of a 40 s run at most this"),
    "GOAL_Z1": (GOAL_Z1, "deployable goal: max abs z1 over the last quarter of a 40 s run at most this"),
    "RHO_RESOLVED": (RHO_RESOLVED, "rho is reported over a window only when the L1 error estimate of D^a alpha "
                                   "there is at most this fraction of sup |rho|, else 'not resolved'"),
}
