"""What the render children share: a view dollied along its axis, FilterSettings from a JSON config."""
import dataclasses

import numpy as np


def dolly(base, view, distance: float):
    """The view moved along its axis about the point it looks at (the hair's centre): distance x as far."""
    if distance == 1.0:
        return view
    hair = base.hair_prims()
    lo = np.min([np.nanmin(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in hair], axis=0)
    hi = np.max([np.nanmax(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in hair], axis=0)
    c2w = np.linalg.inv(view.world_to_camera)
    eye, fwd = c2w[3, :3], -c2w[2, :3] / np.linalg.norm(c2w[2, :3])
    target = eye + fwd * float(np.dot(0.5 * (lo + hi) - eye, fwd))
    c2w[3, :3] = target + distance * (eye - target)
    return dataclasses.replace(view, world_to_camera=np.linalg.inv(c2w))


def filter_settings(FilterSettings, spec: dict):
    """FilterSettings from a JSON config (lists back to the tuples it takes)."""
    return FilterSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()})
