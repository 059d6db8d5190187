"""Labelling three-finger grasps by hand (``sgdn label``), the library half of the web app.

* :mod:`sgdn.label.document`: what a person draws on one image (triangle grasps, brush and
  eraser strokes, an imported painted layer), checked, and turned into the authors' per-pixel
  label (:mod:`sgdn.data.labels`) and into parallel-jaw rectangles;
* :mod:`sgdn.label.session`: a folder of images and an output folder: which images there are,
  what was saved for each, atomic saves on every change, pre-fill from ``--data`` labels or an
  assistant, and imported label files; with its parts :mod:`sgdn.label.images` (the images
  and their files in the output folder), :mod:`sgdn.label.assist` (the assistants: the
  geometric labeller or a model), :mod:`sgdn.label.uploads` (label files a person gives) and
  :mod:`sgdn.label.errors` (:class:`~sgdn.label.errors.LabelError`, a request that cannot be
  done).

The web pages and their HTTP routes are in :mod:`sgdn.serve.webapp`.
"""
