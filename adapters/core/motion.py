"""Tool motion under speed and acceleration limits (a UR5-like arm moving its tool in a straight line).

Free-space moves are timed in closed form; stepped moves get their profile sampled at the physics
step, so simulated time adds up the same way in both.
"""

from __future__ import annotations

import math


def profile_time(distance: float, v_max: float, a_max: float) -> float:
    """Duration of a rest-to-rest move with a trapezoidal (or triangular) speed profile."""
    d = abs(distance)
    if d <= 0:
        return 0.0
    if d >= v_max * v_max / a_max:          # reaches v_max: accelerate, cruise, brake
        return d / v_max + v_max / a_max
    return 2.0 * math.sqrt(d / a_max)        # triangle: never reaches v_max


def move_time(a, b, v_max: float, a_max: float) -> float:
    return profile_time(math.dist(a, b), v_max, a_max)


def trapezoid(distance: float, v_max: float, a_max: float, dt: float) -> list[float]:
    """Positions along a rest-to-rest move of `distance`, one per step of `dt`; the last is `distance`."""
    total = profile_time(distance, v_max, a_max)
    n = max(1, int(math.ceil(total / dt)))
    v_peak = min(v_max, math.sqrt(abs(distance) * a_max))
    t_acc = v_peak / a_max
    out = []
    for i in range(1, n + 1):
        t = min(i * dt, total)
        if t < t_acc:
            s = 0.5 * a_max * t * t
        elif t > total - t_acc:
            r = total - t
            s = abs(distance) - 0.5 * a_max * r * r
        else:
            s = 0.5 * a_max * t_acc * t_acc + v_peak * (t - t_acc)
        out.append(math.copysign(s, distance))
    out[-1] = distance
    return out


def push_jaw_yaw(direction_rad: float) -> float:
    """The jaws' closing direction, in [0, pi), for a push along the table direction `direction_rad`:
    across it, so that the closed fingers meet what they push with their side edges. A soft finger
    bends about the axis across its jaw, which then lies along the push: it meets the push stiff, not
    folding (its springs take the load only along the closing direction)."""
    return (direction_rad + math.pi / 2) % math.pi
