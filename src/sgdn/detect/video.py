"""Grasps in live video: a file or a camera in, an annotated MP4 and one JSON line per frame out.

Frames are read by a reader thread into a short queue while the network works on the previous
ones, so detection never waits for decoding; the frames waiting when the network is free are
detected together, up to ``max_batch`` (a camera that runs faster than the network is never
more than a few frames behind). Writes ``OUT/video.mp4`` (the frames with the detected
triangles) and ``OUT/frames.jsonl`` (``{"frame", "time_s", "grasps", "no_grasp"}`` a line, the
grasp keys of PRED.json in the frame's pixels). An ``OUT`` holding either, or an earlier run's
results, is refused before any work unless ``overwrite`` (:func:`plan_video_outputs`), which
removes the earlier run's files first (:mod:`sgdn.detect.outputs`).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from pathlib import Path

from sgdn.detect.detector import GraspDetector
from sgdn.detect.outputs import VIDEO_OUTPUTS, check_outputs, record_outputs, remove_earlier_outputs
from sgdn.io import atomic_write, check_writable

_END = object()


def _reader(capture, frames: queue.Queue, max_frames: int | None, stop: threading.Event) -> None:
    import cv2

    count = 0
    try:
        while not stop.is_set() and (max_frames is None or count < max_frames):
            ok, bgr = capture.read()
            if not ok:
                break
            frames.put(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            count += 1
    finally:
        frames.put(_END)


def open_source(source: str | int):
    """A ``cv2.VideoCapture`` of a file path or a camera index, with a clear error."""
    import cv2

    if isinstance(source, str) and not Path(source).is_file():
        raise FileNotFoundError(f"video file {source} does not exist")
    capture = cv2.VideoCapture(source)
    if not capture.isOpened():
        kind = "camera" if isinstance(source, int) else "video file"
        raise ValueError(f"cannot open {kind} {source} (OpenCV could not read it)")
    return capture


def plan_video_outputs(out: Path, overwrite: bool) -> None:
    """Refuse, before any work, an ``out`` holding ``video.mp4``, ``frames.jsonl`` or an
    earlier run's results unless ``overwrite`` (``ValueError``: exit 2), and one that cannot
    be written."""
    check_outputs(out, [out / name for name in VIDEO_OUTPUTS], overwrite)
    check_writable(out / VIDEO_OUTPUTS[0])


def predict_video(
    detector: GraspDetector,
    source: str | int,
    out: str | Path,
    top_k: int = 1,
    max_frames: int | None = None,
    max_batch: int = 4,
    log=print,
    overwrite: bool = False,
) -> dict:
    """Detect grasps in every frame of ``source`` (module docstring); returns ``{"frames",
    "seconds", "fps"}`` (frames per second end to end: reading, detection, drawing, writing).
    ``overwrite``: see the module docstring."""
    import cv2

    from sgdn.detect.drawing import draw_grasps

    out = Path(out)
    plan_video_outputs(out, overwrite)
    capture = open_source(source)
    rate = capture.get(cv2.CAP_PROP_FPS) or 30.0
    if overwrite:
        remove_earlier_outputs(out, log)
    record_outputs(out, VIDEO_OUTPUTS, done=False)
    frames: queue.Queue = queue.Queue(maxsize=2 * max_batch)
    stop = threading.Event()
    reader = threading.Thread(target=_reader, args=(capture, frames, max_frames, stop), daemon=True)
    writer, lines, count = None, [], 0
    partial = out / ".video.partial.mp4"  # renamed to video.mp4 once complete
    started = time.perf_counter()
    reader.start()
    try:
        for batch in _batches(frames, max_batch):
            for image, detection in zip(batch, detector.detect(batch, top_k=top_k), strict=True):
                if writer is None:
                    writer = _video_writer(partial, rate, image.shape)
                writer.write(cv2.cvtColor(draw_grasps(image, detection.grasps), cv2.COLOR_RGB2BGR))
                grasps = [{**g.as_dict(), "base": g.base} for g in detection.grasps]
                record = {
                    "frame": count,
                    "time_s": count / rate,
                    "grasps": grasps,
                    "no_grasp": not grasps,
                }
                lines.append(json.dumps(record))
                count += 1
    finally:
        stop.set()
        reader.join(timeout=10)
        capture.release()
        if writer is not None:
            writer.release()
    seconds = time.perf_counter() - started
    if writer is not None:
        partial.replace(out / "video.mp4")
    atomic_write(
        out / "frames.jsonl", lambda f: f.write("".join(f"{ln}\n" for ln in lines).encode())
    )
    record_outputs(out, ["video.mp4"] * (writer is not None) + ["frames.jsonl"], done=True)
    if count == 0:
        raise ValueError(f"no frame could be read from {source}")
    result = {"frames": count, "seconds": seconds, "fps": count / seconds if seconds else 0.0}
    log(
        f"{count} frames in {seconds:.1f} s: {result['fps']:.1f} frames/s end to end; wrote {out}/video.mp4, frames.jsonl"
    )
    return result


def _batches(frames: queue.Queue, max_batch: int):
    """Lists of the frames waiting (at least one), until the reader ends."""
    while True:
        item = frames.get()
        if item is _END:
            return
        batch = [item]
        while len(batch) < max_batch:
            try:
                item = frames.get_nowait()
            except queue.Empty:
                break
            if item is _END:
                yield batch
                return
            batch.append(item)
        yield batch


def _video_writer(path: Path, rate: float, shape):
    import cv2

    height, width = shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), rate, (width, height))
    if not writer.isOpened():
        raise OSError(f"cannot write the video {path} (OpenCV's MP4 writer is unavailable)")
    return writer
