"""Prescribed starting shapes: bend a straight beam model into an arc.

Loading protocols start from shapes the user chooses (the paper's beam is
folded by an indenter; a quicker start is to bend it by hand). ``bend``
maps the straight beam (along x, centred at x = 0) onto a circular arc of
total angle ``angle`` and carries the rigid ends along rigidly, so the
result is a valid configuration for FixRigid.
"""
from __future__ import annotations

import numpy as np


def bend(model, angle_deg, half_length=None):
    """Positions (N, 3) of ``model`` with its beam bent into an arc of total angle ``angle_deg``.

    The beam is the elastic part between x = -half_length and +half_length (mm;
    default: the elastic atoms' extent). Ends bend towards +y. Atoms beyond the
    beam ends (the rigid cases) follow the end rigidly. Returns z = 0 positions.
    """
    p = model.positions
    el = model.body < 0
    if half_length is None:
        half_length = np.abs(p[el, 0]).max()
    a = np.deg2rad(angle_deg)
    out = np.zeros((len(p), 3))
    if abs(a) < 1e-12:
        out[:, :2] = p
        return out
    R = 2 * half_length / a  # arc length 2 half_length over angle a
    x, y = p[:, 0], p[:, 1]
    xc = np.clip(x, -half_length, half_length)
    phi = xc / R
    # a point at distance y from the centre line sits at radius R - y about (0, R)
    out[:, 0] = (R - y) * np.sin(phi)
    out[:, 1] = R - (R - y) * np.cos(phi)
    beyond = np.abs(x) > half_length
    if beyond.any():
        # past the ends: the tangent frame of the end, carried rigidly
        dx = x[beyond] - xc[beyond]
        ph = phi[beyond]
        out[beyond, 0] += dx * np.cos(ph)
        out[beyond, 1] += dx * np.sin(ph)
    return out
