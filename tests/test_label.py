"""The labelling half of the web app without a browser: label documents and their per-pixel
labels, the session's files (atomic saves, foreign and unreadable files kept, --data and
assist pre-fill, imports), the labelling routes, and the service's maps and image-size limit."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import huge_png_header, write_tiny_checkpoint
from sgdn.data.labels import format_label_text, label_from_rectangles, label_from_text
from sgdn.data.spec import open_dataset
from sgdn.label.document import (
    DocumentError,
    LabelDocument,
    grasps_from_rectangles,
    parse_document,
    rasterise,
    saved_label,
)
from sgdn.label.errors import LabelError
from sgdn.label.session import LabelSession, LabelSettings
from sgdn.label.uploads import import_label_file

SHAPE = (60, 80)


def grasp(x, y, theta, width, mode="one", jaw=20.0):
    return {
        "kind": "grasp",
        "x": x,
        "y": y,
        "theta": theta,
        "width": width,
        "mode": mode,
        "jaw": jaw,
    }


def paint(points, radius, mode="any", theta=0.0, width=10.0):
    return {"kind": "paint", "points": points, "radius": radius, "mode": mode, "theta": theta,
            "width": width}  # fmt: skip


def same_label(a, b) -> bool:
    return all(
        getattr(a, k).dtype == getattr(b, k).dtype
        and np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
        for k in ("confidence", "angles", "any_angle", "width")
    )


# --- documents -------------------------------------------------------------------------------


def test_modes_become_the_three_line_kinds_of_the_authors_format():
    for mode, fields in (("one", 4), ("two", 5), ("any", 3)):
        text, label = saved_label(parse_document({"items": [grasp(40, 30, 0.7, 24, mode)]}), SHAPE)
        lines = text.splitlines()
        assert lines and all(len(line.split()) == fields for line in lines), mode
        if mode == "two":
            angles = label.angles[:2, 30, 40]
            assert sorted(angles) == pytest.approx(sorted([0.7, 0.7 + math.pi]), abs=1e-6)


def test_a_drawn_grasp_labels_the_region_relabel_gives_its_rectangle():
    rects = np.array([[40, 30, 0.3, 30, 15], [50, 25, -1.0, 25, 20], [20, 20, 2.0, 12, 8]])
    document = LabelDocument(None, list(grasps_from_rectangles(rects, directional=False)))
    assert all(g.mode == "two" for g in document.grasps())
    assert same_label(rasterise(document, SHAPE), label_from_rectangles(rects, SHAPE))
    one_way = LabelDocument(None, list(grasps_from_rectangles(rects, directional=True)))
    assert same_label(rasterise(one_way, SHAPE), label_from_rectangles(rects, SHAPE, True))


def test_strokes_replace_and_erase_grasps_union():
    items = [grasp(40, 30, 0.5, 20), grasp(40, 30, 2.0, 30), paint([[10, 10], [20, 10]], 2.0)]
    label = rasterise(parse_document({"items": items}), SHAPE)
    assert sorted(a for a in label.angles[:, 30, 40] if np.isfinite(a)) == pytest.approx([0.5, 2.0])
    assert label.width[30, 40] == pytest.approx(25.0)  # the mean of the two grasps
    assert label.any_angle[10, 15] and label.width[10, 15] == 10.0
    items.append(paint([[40, 30]], 1.0, "one", theta=1.0, width=5.0))  # paints over the grasps
    items.append({"kind": "erase", "points": [[10, 10], [20, 10]], "radius": 3.0})
    label = rasterise(parse_document({"items": items}), SHAPE)
    assert [a for a in label.angles[:, 30, 40] if np.isfinite(a)] == pytest.approx([1.0])
    assert label.width[30, 40] == 5.0
    assert label.confidence[10, 15] == 0
    items.append(grasp(15, 10, 0.0, 10))  # drawn after the eraser: there again
    assert rasterise(parse_document({"items": items}), SHAPE).confidence[10, 15] == 1


def test_the_base_layer_is_kept_under_later_items_and_cut_by_strokes():
    base_text, base = saved_label(parse_document({"items": [grasp(40, 30, 0.5, 20, "two")]}), SHAPE)
    document = parse_document({"base": base_text, "items": []})
    assert same_label(saved_label(document, SHAPE)[1], base)
    document = parse_document(
        {"base": base_text, "items": [{"kind": "erase", "points": [[40, 30]], "radius": 30.0}]}
    )
    assert saved_label(document, SHAPE)[1].num_pixels == 0


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0, 79), st.floats(0, 59), st.floats(-10, 10), st.floats(0, 150),
            st.sampled_from(["one", "two", "any"]), st.floats(0.5, 60),
        ),
        max_size=6,
    ),
    st.lists(st.tuples(st.floats(0, 79), st.floats(0, 59), st.floats(0.5, 6)), max_size=3),
)  # fmt: skip
def test_what_is_saved_reads_back_bit_for_bit(grasps, dabs):
    items = [grasp(x, y, t, w, m, j) for x, y, t, w, m, j in grasps]
    items += [paint([[x, y]], r, "two", theta=1.234567891, width=33.33333) for x, y, r in dabs]
    text, label = saved_label(parse_document({"items": items}), SHAPE)
    assert format_label_text(label) == text  # the text is a fixed point of read + write
    assert same_label(label_from_text(text, SHAPE), label)


def test_bad_documents_name_the_field():
    cases = [
        ([], "JSON object"),
        ({"items": [{"kind": "box"}]}, "items[0].kind must be 'grasp', 'paint' or 'erase'"),
        ({"items": [grasp(1, 2, float("nan"), 3)]}, "items[0].theta must be a finite number"),
        ({"items": [grasp(1, 2, 0, -3)]}, "items[0].width must be in"),
        ({"items": [{**grasp(1, 2, 0, 3), "mode": "three"}]}, "items[0].mode must be one of"),
        ({"items": [{"kind": "erase", "points": [], "radius": 2}]}, "items[0].points"),
        ({"items": [], "colour": 1}, "unknown document field(s) ['colour']"),
        ({"base": "1 2 3 4 5 6\n"}, "the base layer:1"),
    ]
    for data, words in cases:
        with pytest.raises(DocumentError, match=None) as error:
            parse_document(data, SHAPE)
        assert words in str(error.value), (data, str(error.value))


# --- the session -----------------------------------------------------------------------------


def scene(seed: int, shape=SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """An RGB image with one bar and its mask (object 1)."""
    rng = np.random.default_rng(seed)
    rgb = np.full((*shape, 3), 120, np.uint8)
    mask = np.zeros(shape, np.uint16)
    x = int(rng.integers(25, shape[1] - 25))
    cv2.rectangle(mask, (x - 4, 15), (x + 4, shape[0] - 15), 1, -1)
    rgb[mask > 0] = (200, 60, 40)
    return rgb, mask


def write_image(path: Path, rgb: np.ndarray) -> Path:
    cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))
    return path


def session_for(tmp_path: Path, names=("a.png", "b.jpg"), **settings) -> LabelSession:
    images = tmp_path / "images"
    images.mkdir(exist_ok=True)
    for k, name in enumerate(names):
        rgb, mask = scene(k)
        write_image(images / name, rgb)
        cv2.imwrite(str(images / f"{Path(name).stem}mask.png"), mask)
    return LabelSession(LabelSettings(images, tmp_path / "out", **settings))


def test_save_writes_the_files_atomically_and_reopening_gives_the_document(tmp_path):
    session = session_for(tmp_path, names=("a.png", "b.jpg", "c.bmp", "0_abc_RGB.png"))
    assert [e.image_id for e in session.entries] == ["0_abc", "a", "b", "c"]
    document = {"items": [grasp(40, 30, 0.5, 20, "two"), paint([[10, 10]], 2.0)]}
    for index in range(4):
        assert session.open(index)["origin"] == "empty"
        saved = session.save(index, document)
        assert saved["saved"] and saved["stats"]["pixels"] > 0
    out = tmp_path / "out"
    names = sorted(p.name for p in out.iterdir())
    assert {
        "aLabel.txt",
        "acpos.txt",
        "aGrasps.json",
        "a.png",
        "b.jpg",
        "c.png",
        "0_abc.png",
    } <= set(names)
    assert not [n for n in names if n.endswith(".tmp")]
    reopened = LabelSession(LabelSettings(tmp_path / "images", out))
    opened = reopened.open(1)
    assert opened["origin"] == "saved" and opened["document"] == parse_document(document).as_dict()
    assert reopened.summary()["labelled"] == 4
    dataset = open_dataset(f"sgdn:{out}")
    assert sorted(dataset.image_ids) == ["0_abc", "a", "b", "c"]
    for k, image_id in enumerate(dataset.image_ids):
        _, want = saved_label(parse_document(document), SHAPE)
        assert same_label(dataset[k].label, want), image_id
    rects = (out / "acpos.txt").read_text().split("\n")
    assert len([line for line in rects if line]) == 4  # one rectangle for the two-way grasp


def test_files_of_other_tools_are_kept(tmp_path):
    session = session_for(tmp_path, names=("a.png", "b.png", "c.png"))
    out = tmp_path / "out"
    # a's Label.txt from another tool (readable, no Grasps.json): the base layer
    rects = np.array([[40, 30, 0.5, 20, 10]])
    (out / "aLabel.txt").write_text(format_label_text(label_from_rectangles(rects, SHAPE)))
    opened = session.open(0)
    assert opened["origin"] == "label-file" and opened["document"]["base"]
    assert "as a painted layer" in opened["messages"][0]
    # b's is unreadable: an empty start, the message, and the file kept when saved
    (out / "bLabel.txt").write_text("<annotation><object>mug</object></annotation>\n")
    opened = session.open(1)
    assert opened["origin"] == "empty" and "not a label sgdn can read" in opened["messages"][0]
    saved = session.save(1, {"items": [grasp(40, 30, 0.5, 20)]})
    kept = list(out.glob("bLabel.txt.unreadable-*"))
    assert len(kept) == 1 and "<annotation>" in kept[0].read_text()
    assert "kept the earlier bLabel.txt" in saved["messages"][0]
    # c saved by sgdn, then its Label.txt changed by hand: the Label.txt wins, the old
    # Grasps.json is kept
    session.save(2, {"items": [grasp(40, 30, 0.5, 20)]})
    (out / "cLabel.txt").write_text("30 40 10.0000\n")
    fresh = LabelSession(LabelSettings(tmp_path / "images", out))
    opened = fresh.open(2)
    assert (
        opened["origin"] == "label-file"
        and "was changed after sgdn label saved it" in opened["messages"][0]
    )
    fresh.save(2, opened["document"])
    assert len(list(out.glob("cGrasps.json.stale-*"))) == 1


def test_bad_images_and_folders_are_named(tmp_path):
    images = tmp_path / "images"
    images.mkdir()
    (images / "notes.png").write_text("hello")
    (images / "huge.png").write_bytes(huge_png_header())
    session = LabelSession(LabelSettings(images, tmp_path / "out"))
    with pytest.raises(LabelError, match="over the limit of 50 MP") as error:
        session.open(0)
    assert error.value.status == 413
    with pytest.raises(LabelError, match="cannot label notes.png"):
        session.open(1)
    with pytest.raises(LabelError, match="no image 5"):
        session.open(5)
    (images / "notes.jpg").write_bytes(b"x")
    with pytest.raises(ValueError, match="same image id 'notes'"):
        LabelSession(LabelSettings(images, tmp_path / "out"))
    with pytest.raises(FileNotFoundError, match="no images"):
        LabelSession(LabelSettings(tmp_path / "out", tmp_path / "elsewhere"))


def test_data_rectangles_become_editable_two_way_grasps(tmp_path, cornell_samples):
    dataset = open_dataset(f"cornell:{cornell_samples}")
    sample = dataset[0]
    images = tmp_path / "images"
    images.mkdir()
    write_image(images / f"{sample.image_id}r.png", sample.image)
    session = LabelSession(
        LabelSettings(images, tmp_path / "out", data=f"cornell:{cornell_samples}")
    )
    assert session.entries[0].image_id == sample.image_id
    opened = session.open(0)
    assert opened["origin"] == "data" and "two-way grasps" in opened["messages"][0]
    document = parse_document(opened["document"])
    assert len(document.grasps()) == len(sample.rectangles)
    _, label = saved_label(document, sample.image.shape[:2])
    relabelled = label_from_rectangles(sample.rectangles, sample.image.shape[:2])
    text = format_label_text(relabelled)
    assert same_label(label, label_from_text(text, sample.image.shape[:2]))  # = sgdn relabel's


def test_assistants_prefill_and_imports(tmp_path):
    session = session_for(tmp_path, names=("a.png",), assist="geometric")
    opened = session.open(0)
    assert opened["origin"] == "assist" and "geometric labeller" in opened["messages"][0]
    assert opened["stats"]["pixels"] > 0
    (tmp_path / "images" / "amask.png").unlink()
    fresh = LabelSession(LabelSettings(tmp_path / "images", tmp_path / "out2", assist="geometric"))
    with pytest.raises(LabelError, match="needs a mask or depth for a"):
        fresh.assist(0)

    from sgdn.detect.detector import GraspDetector

    checkpoint = write_tiny_checkpoint(tmp_path / "tiny.pt", 12, seed=1)
    detector = GraspDetector.from_checkpoint(checkpoint, confidence_threshold=0.0)
    model = LabelSession(
        LabelSettings(tmp_path / "images", tmp_path / "out3", assist=str(checkpoint)), detector
    )
    proposal = model.assist(0)
    assert 1 <= len(proposal["items"]) <= 10 and proposal["items"][0]["jaw"] == detector.base_px

    cpos = "10 10\n30 10\n30 20\n10 20\n"
    assert import_label_file("pcd0100cpos.txt", cpos.encode(), SHAPE)["items"][0]["mode"] == "two"
    jacquard = "20;30;45;25;10\r\n"
    assert (
        import_label_file("0_abc_grasps.txt", jacquard.encode(), SHAPE)["items"][0]["width"] == 25
    )
    rectangles = "20 30 4.0 25 10\n"
    assert (
        import_label_file("xRectangles.txt", rectangles.encode(), SHAPE)["items"][0]["mode"]
        == "one"
    )
    assert (
        import_label_file("xLabel.txt", b"3 4 1.0 20\n", SHAPE)["base"] == "3 4 1.000000 20.0000\n"
    )
    for name, data, words in (
        ("labelme.json", b'{"shapes": []}', "is JSON"),
        ("voc.xml", b"<annotation/>", "is XML"),
        ("notes.txt", b"a grasp here\n", "is not a label file sgdn reads"),
        ("xLabel.txt", b"99 4 1.0 20\n", "outside the 60x80 image"),
        ("pcd0100cpos.txt", b"1 2\n3 4\n", "not a multiple of 4"),
    ):
        with pytest.raises(LabelError, match=None) as error:
            import_label_file(name, data, SHAPE)
        assert words in error.value.message and "nothing was imported" in error.value.message


# --- the routes ------------------------------------------------------------------------------


def test_label_routes_and_the_service_maps(tmp_path):
    from sgdn.decoding import decode_maps
    from sgdn.detect.detector import GraspDetector
    from sgdn.serve.app import create_app

    session = session_for(tmp_path, names=("a.png",))
    checkpoint = write_tiny_checkpoint(tmp_path / "tiny.pt", 12, seed=2)
    detector = GraspDetector.from_checkpoint(checkpoint)
    with TestClient(create_app(detector, labelling=session)) as client:
        assert client.get("/").status_code == 200 and "sgdn" in client.get("/").text
        assert client.get("/static/label.js").status_code == 200
        app = client.get("/v1/app").json()
        assert app["labelling"] and app["model"]["num_angle_bins"] == 12
        assert client.get("/v1/label/session").json()["total"] == 1
        assert client.get("/v1/label/images/0/file").headers["content-type"] == "image/png"
        bad = client.put("/v1/label/images/0", content=b"{nope")
        assert bad.status_code == 400 and "not saved" in bad.json()["error"]
        bad = client.put("/v1/label/images/0", json={"items": [{"kind": "grasp"}]})
        assert bad.status_code == 422 and "missing" in bad.json()["error"]
        good = client.put("/v1/label/images/0", json={"items": [grasp(40, 30, 0.5, 20)]})
        assert good.status_code == 200 and good.json()["overlay"].startswith(
            "data:image/png;base64,"
        )
        assert client.post("/v1/label/images/0/assist").status_code == 409  # no assistant
        refused = client.post("/v1/label/images/0/import", files={"file": ("a.json", b"{}")})
        assert refused.status_code == 422 and "is JSON" in refused.json()["error"]
        assert client.get("/v1/label/images/3").status_code == 404

        # maps=true: the network's maps, as the local detector computes them
        image = (tmp_path / "images" / "a.png").read_bytes()
        answer = client.post(
            "/v1/detect", files={"image": ("a.png", image, "image/png")}, data={"maps": "true"}
        ).json()
        local = detector.detect(str(tmp_path / "images" / "a.png"), return_maps=True).maps
        maps = answer["maps"]
        for key, name in (("confidence", "confidence"), ("angle", "angle"), ("width_px", "width")):
            import base64

            got = np.frombuffer(base64.b64decode(maps[key]), "<f4").reshape(
                maps["height"], maps["width"]
            )
            np.testing.assert_allclose(got, local[name], atol=1e-5)
        assert decode_maps  # the same decode the detector uses
        bad = client.post(
            "/v1/detect", files={"image": ("a.png", image, "image/png")}, data={"maps": "yes"}
        )
        assert bad.status_code == 422 and "'maps' must be true or false" in bad.json()["error"]
        huge = huge_png_header(10000, 6000)
        refused = client.post("/v1/detect", files={"image": ("h.png", huge, "image/png")})
        assert refused.status_code == 413 and "10000 x 6000 = 60 MP" in refused.json()["error"]


def test_without_a_model_detection_answers_503(tmp_path):
    from sgdn.serve.app import create_app

    with TestClient(create_app(None, labelling=session_for(tmp_path, names=("a.png",)))) as client:
        refused = client.post("/v1/detect", files={"image": ("a.png", b"x", "image/png")})
        assert refused.status_code == 503 and "no model is loaded" in refused.json()["error"]
        assert client.get("/v1/app").json()["model"] is None


def test_the_command_refuses_an_assist_it_does_not_know(tmp_path, capsys):
    from sgdn.cli import main

    (tmp_path / "images").mkdir()
    code = main(["label", "--images", str(tmp_path / "images"), "--out", str(tmp_path / "out"),
                 "--assist", "sgdn-cornell-v1", "--no-browser"])  # fmt: skip
    assert code == 2
    assert (
        "expected 'geometric', a checkpoint file or a shipped model (tabletop-small"
        in capsys.readouterr().err
    )


def test_sidecar_is_json_with_the_label_digest(tmp_path):
    session = session_for(tmp_path, names=("a.png",))
    session.save(0, {"items": [grasp(40, 30, 0.5, 20)]})
    data = json.loads((tmp_path / "out" / "aGrasps.json").read_text())
    import hashlib

    digest = hashlib.sha256((tmp_path / "out" / "aLabel.txt").read_bytes()).hexdigest()
    assert data["label_sha256"] == digest and data["image_size"] == list(SHAPE)
