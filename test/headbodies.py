"""The head's moving bodies from its geometry alone: an independent model the tests check
the kernel's dynamics against (test_dynamics, test_gantry_dynamics)."""

from __future__ import annotations

import math

import numpy as np

from engraver_ros.core import MachineParams

__all__ = ['bodies', 'rotation']


def rotation(a: float, b: float) -> np.ndarray:
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return rx @ ry


def bodies(p: MachineParams, x: np.ndarray) -> list[tuple[float, np.ndarray, str, np.ndarray]]:
    """Every moving body as (mass, centre of mass in base_link, kind, orientation data)."""
    a, b, z = x
    rot = rotation(a, b)
    n = rot[:, 2]
    centre = -z * n
    out = []
    for t in np.radians([210.0, 90.0, 330.0]):
        c = np.array([math.cos(t), math.sin(t), 0.0])
        d = centre + rot @ (p.r2_m * c) - p.r1_m * c
        u = d / np.linalg.norm(d)
        out.append((p.cylinder_mass_kg, p.r1_m * c + p.cylinder_com_m * u, 'cylinder', u))
        out.append((p.piston_mass_kg, p.r1_m * c + (np.linalg.norm(d) - p.piston_com_m) * u,
                    'piston', u))
    out.append((p.platform_mass_kg, centre - p.platform_com_offset_m * n, 'platform', rot))
    out.append((p.chain_mass_kg, -p.chain_com_m * n, 'chain', rot))
    out.append((p.payload_mass_kg, -(z + p.tool_length_m) * n, 'payload', rot))
    return out
