"""sgdn: segmentation-based grasp detection for unsymmetrical three-finger grippers.

Conventions used everywhere in the package (restated where they are used):

* Image coordinates: ``x`` = column (pointing right), ``y`` = row (pointing down), in pixels.
  Arrays are indexed ``[row, col]``.
* Angles are radians, counter-clockwise *on screen* from the +x axis, so the unit direction of
  angle ``theta`` in pixel coordinates is ``(cos theta, -sin theta)``.
* Three-finger grasps are directional: ``theta`` in ``[0, 2*pi)`` points from the grasp centre to
  the apex (single-finger side); ``theta`` and ``theta + pi`` are different grasps.
  Parallel-jaw rectangles are symmetric: their angle is only defined modulo ``pi``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sgdn")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from sgdn.geometry import GraspRectangle, TriangleGrasp

__all__ = ["GraspRectangle", "TriangleGrasp", "__version__"]
