"""The grasp service: ``sgdn serve`` answers ``POST /v1/detect`` over HTTP (FastAPI + uvicorn).

* :mod:`sgdn.serve.requests`: a request's fields (multipart or JSON with base64) into a
  :class:`~sgdn.detect.detector.DetectRequest`, or a 4xx :class:`RequestError` saying what was
  expected;
* :mod:`sgdn.serve.batcher`: concurrent requests batched on the device (one model, one
  network pass per batch);
* :mod:`sgdn.serve.app`: the FastAPI application (``/v1/detect``, ``/v1/model``, ``/healthz``,
  the OpenAPI page at ``/docs``);
* :mod:`sgdn.serve.server`: settings and the uvicorn server (graceful shutdown).

The client is :class:`sgdn.client.GraspClient`.
"""

from sgdn.extras import require

require("serve", "fastapi")  # every module here serves over FastAPI: say which extra, once
