"""The extrinsic T_cam<-laser, resolved in one place for every path (bag, live, library).

``extrinsic.source: tf_static`` (default) looks the camera's optical frame up from the laser
frame through the transform tree (``/tf_static``: laser -> base_link -> camera_link -> optical
frame); ``parameters`` builds it from ``extrinsic.camera_in_laser_xyz/rpy`` (the optical
frame's pose in the laser frame), which is also the fallback when
``extrinsic.fallback_to_parameters`` is set and the tree has no chain.
"""

from __future__ import annotations

from collections.abc import Callable

from ..params import Params
from ..types import Transform

__all__ = ["SOURCE_PARAMETERS", "SOURCE_TF", "extrinsic_from_params", "resolve_extrinsic"]

SOURCE_TF = "tf_static"
SOURCE_PARAMETERS = "parameters"

Lookup = Callable[[str, str], "Transform | None"]


def extrinsic_from_params(params: Params, laser_frame: str, camera_frame: str) -> Transform:
    """T_cam<-laser from ``extrinsic.camera_in_laser_xyz/rpy`` (the camera optical frame's pose
    in the laser frame, metres / radians)."""
    e = params.extrinsic
    pose = Transform.from_rpy(
        tuple(e.camera_in_laser_xyz), tuple(e.camera_in_laser_rpy),
        target=laser_frame, source=camera_frame,
    )
    return pose.inverse()


def resolve_extrinsic(params: Params, lookup: Lookup | None, laser_frame: str,
                      camera_frame: str) -> tuple[Transform | None, str]:
    """(T_cam<-laser, source) with source ``tf_static`` or ``parameters``; (None, "") when
    the tree (`lookup(target, source)`, None: no tree) has no chain and no fallback is
    allowed."""
    e = params.extrinsic
    laser_frame, camera_frame = laser_frame.lstrip("/"), camera_frame.lstrip("/")
    if e.source == SOURCE_PARAMETERS:
        return extrinsic_from_params(params, laser_frame, camera_frame), SOURCE_PARAMETERS
    found = lookup(camera_frame, laser_frame) if lookup is not None else None
    if found is not None:
        return found, SOURCE_TF
    if e.fallback_to_parameters:
        return extrinsic_from_params(params, laser_frame, camera_frame), SOURCE_PARAMETERS
    return None, ""
