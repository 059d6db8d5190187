"""Grasp detection at inference time: decoding the network's maps, the detector API, drawing,
export and benchmarks.

* :mod:`sgdn.detect.postprocess`: best grasp and multi-grasp peaks from :class:`GraspOutputs`;
* :mod:`sgdn.detect.detector`: :class:`GraspDetector` (images in, grasps in original pixels out);
* :mod:`sgdn.detect.drawing`: overlays of triangles and the network's maps;
* :mod:`sgdn.detect.export`: ONNX and TorchScript export;
* :mod:`sgdn.detect.bench`: latency and throughput measurements.
"""

from sgdn.decoding import GraspDecoding, best_grasps, decode_best, peak_grasps

__all__ = ["GraspDecoding", "best_grasps", "decode_best", "peak_grasps"]
