"""Grasp detection at inference time: the detector API and what is built on it.

* :mod:`sgdn.detect.detector`: :class:`GraspDetector` (images in, grasps in original pixels
  out; the maps are decoded by :mod:`sgdn.decoding`, shared with training validation), built
  from the model's config (its ``detect`` section, :class:`sgdn.config.DetectConfig`) in
  stages: :mod:`~sgdn.detect.preprocess`, :mod:`~sgdn.detect.network`, the decoder,
  :mod:`~sgdn.detect.postprocess` (with :mod:`~sgdn.detect.opening`), :mod:`~sgdn.detect.poses`;
  what it takes and gives: :mod:`~sgdn.detect.results`;
* :mod:`sgdn.detect.inputs`: reading images, depth maps and camera files;
* :mod:`sgdn.detect.predict`: ``sgdn predict``'s per-image JSON and overlays;
* :mod:`sgdn.detect.evaluate`: scoring a detector or a predictions file on a dataset;
* :mod:`sgdn.detect.drawing`: overlays of triangles and the network's maps;
* :mod:`sgdn.detect.export`: ONNX and TorchScript export;
* :mod:`sgdn.detect.bench`: latency and throughput measurements.
"""

from sgdn.decoding import GraspDecoding, best_grasps, decode_best, peak_grasps

__all__ = ["GraspDecoding", "best_grasps", "decode_best", "peak_grasps"]
