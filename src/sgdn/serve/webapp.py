"""The web app's routes: its static pages, and the labelling API of ``sgdn label``.

The pages are plain files in ``sgdn/serve/static/`` (shipped in the package; no build step,
nothing from another host). Routes:

* ``GET /``: the viewer (detections of the loaded model on your images or the webcam);
  ``GET /label``: the labeller (a page that says how to start one when there is no session);
  ``GET /static/...``: the pages' scripts and styles;
* ``GET /v1/app``: what the pages need to know: the model (or null), whether a labelling
  session runs, the largest image accepted;
* with a :class:`~sgdn.label.session.LabelSession`: ``GET /v1/label/session`` (images,
  progress, gripper), ``GET /v1/label/images/{i}`` (the document, its origin, messages, the
  label's overlay), ``GET /v1/label/images/{i}/file`` (the image), ``PUT /v1/label/images/{i}``
  (save a document: JSON body), ``POST /v1/label/images/{i}/assist`` and
  ``POST /v1/label/images/{i}/import`` (multipart ``file``): proposals the page adds as an
  undoable change.

Errors are ``{"error": message}`` with a 4xx status, as in the rest of the service.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from sgdn.detect.inputs import MAX_IMAGE_PIXELS
from sgdn.io import loads_json
from sgdn.label.errors import LabelError
from sgdn.label.session import LabelSession
from sgdn.serve.requests import RequestError

STATIC = Path(__file__).resolve().parent / "static"
NO_CACHE = {"Cache-Control": "no-cache"}


def add_webapp(app: FastAPI, model: dict | None, labelling: LabelSession | None) -> None:
    """Add the pages and, with ``labelling``, the labelling API to ``app`` (module docstring)."""
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers=NO_CACHE)

    app.add_api_route("/", page, methods=["GET"], include_in_schema=False)
    app.add_api_route("/label", page, methods=["GET"], include_in_schema=False)

    @app.get("/v1/app")
    async def app_info() -> dict[str, Any]:
        return {
            "model": model,
            "labelling": labelling is not None,
            "max_image_pixels": MAX_IMAGE_PIXELS,
        }

    if labelling is not None:
        add_label_routes(app, labelling)


def add_label_routes(app: FastAPI, session: LabelSession) -> None:
    @app.exception_handler(LabelError)
    async def label_error(request: Request, error: LabelError):
        return JSONResponse({"error": error.message}, status_code=error.status)

    @app.get("/v1/label/session")
    async def summary() -> dict:
        return await run_in_threadpool(session.summary)

    @app.get("/v1/label/images/{index}")
    async def open_image(index: int) -> dict:
        return await run_in_threadpool(session.open, index)

    @app.get("/v1/label/images/{index}/file")
    async def image_file(index: int) -> FileResponse:
        path, media_type = await run_in_threadpool(session.image_file, index)
        return FileResponse(path, media_type=media_type, headers=NO_CACHE)

    @app.put("/v1/label/images/{index}")
    async def save(index: int, request: Request) -> dict:
        try:
            data = loads_json(await request.body())
        except ValueError as error:
            raise RequestError(
                400, f"not saved: the body is not a JSON document ({error})"
            ) from None
        return await run_in_threadpool(session.save, index, data)

    @app.post("/v1/label/images/{index}/assist")
    async def assist(index: int) -> dict:
        return await run_in_threadpool(session.assist, index)

    @app.post("/v1/label/images/{index}/import")
    async def import_file(index: int, request: Request) -> dict:
        try:
            form = await request.form(max_files=1, max_fields=1)
        except Exception as error:  # the multipart parser's errors: a malformed body
            raise RequestError(
                400, f"send the label file as multipart field 'file' ({error})"
            ) from None
        upload = form.get("file")
        if upload is None or not hasattr(upload, "read"):
            raise RequestError(422, "send the label file as multipart field 'file'")
        data = await upload.read()
        return await run_in_threadpool(session.import_file, index, upload.filename or "", data)
