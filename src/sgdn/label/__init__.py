"""Labelling three-finger grasps by hand (``sgdn label``), the library half of the web app.

* :mod:`sgdn.label.document`: what a person draws on one image (triangle grasps, brush and
  eraser strokes, an imported painted layer), checked, and turned into the authors' per-pixel
  label (:mod:`sgdn.data.labels`) and into parallel-jaw rectangles;
* :mod:`sgdn.label.session`: a folder of images and an output folder: which images there are,
  what was saved for each, atomic saves on every change, pre-fill from ``--data`` labels or an
  assistant (the geometric labeller or a model), and imported label files.

The web pages and their HTTP routes are in :mod:`sgdn.serve.webapp`.
"""
