"""Grounding DINO end to end on a small randomly initialised model with a real BERT-uncased tokenizer."""

import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from dronevla_cli.perception.errors import UnavailableError  # noqa: E402
from dronevla_cli.perception.grounding_dino import (  # noqa: E402
    GroundingDinoDetector,
    build_prompt,
    decode,
    label_for,
    query_token_spans,
)
from dronevla_cli.perception.threaded import ThreadedDetector  # noqa: E402
from dronevla_cli.types import CameraIntrinsics, Frame, ObjectInfo  # noqa: E402

pytestmark = pytest.mark.timeout(120)

OBJECTS = (
    ObjectInfo("red_cup", "cup", "red", ("mug",)),
    ObjectInfo("green_cup", "cup", "green", ("mug",)),
    ObjectInfo("banana", "banana", "yellow"),
)


@pytest.fixture(scope="module")
def detector(tiny_model) -> GroundingDinoDetector:
    return GroundingDinoDetector(
        str(tiny_model), box_threshold=0.0, text_threshold=0.0, device="cpu", objects=OBJECTS
    )


def _frame(t: float = 0.0, w: int = 160, h: int = 120) -> Frame:
    rgb = (np.random.default_rng(int(t * 10)).random((h, w, 3)) * 255).astype(np.uint8)
    return Frame(
        t,
        rgb,
        np.full((h, w), 2.0, np.float32),
        CameraIntrinsics(w, h, 150.0, 150.0, w / 2, h / 2),
        np.eye(4),
    )


def test_prompt_format_and_token_spans_with_the_real_tokenizer(detector):
    queries = ["red cup", "person"]
    assert build_prompt(queries) == "red cup . person ."
    tok = detector.processor.tokenizer
    ids = tok(build_prompt(queries))["input_ids"]
    spans = query_token_spans(tok, queries)
    assert spans == [(1, 3), (4, 5)]
    assert tok.convert_ids_to_tokens(ids) == ["[CLS]", "red", "cup", ".", "person", ".", "[SEP]"]


def test_boxes_come_back_in_pixel_coordinates(detector):
    frame = _frame()
    dets = detector.detect(frame, ["red cup", "banana"])
    # Thresholds 0: every one of the model's 30 queries answers one of ours.
    assert len(dets) == 30
    # The processor's own post-processing on the same outputs gives boxes in continuous image
    # coordinates (pixel i spans [i, i+1)); ours have pixel centres at integers: 0.5 px less.
    from PIL import Image

    inputs = detector.processor(
        images=Image.fromarray(frame.rgb), text="red cup . banana .", return_tensors="pt"
    )
    with torch.inference_mode():
        out = detector.model(**inputs)
    ref = detector.processor.post_process_grounded_object_detection(
        out, inputs["input_ids"], threshold=0.0, text_threshold=0.0, target_sizes=[(120, 160)]
    )[0]
    ref_boxes = np.clip(ref["boxes"].numpy() - 0.5, 0.0, [159, 119, 159, 119])
    spans = query_token_spans(detector.processor.tokenizer, ["red cup", "banana"])
    raw = decode(out.logits[0].numpy(), out.pred_boxes[0].numpy(), spans, 160, 120, 0.0, 0.0)
    assert len(raw) == len(ref_boxes) == 30  # in the model's query order, as the processor's
    assert np.array([r.box_xyxy for r in raw]) == pytest.approx(ref_boxes, abs=1e-3)
    ours = np.array([d.box_xyxy for d in dets])
    assert ours == pytest.approx(
        np.array([r.box_xyxy for r in sorted(raw, key=lambda r: -r.score)]), abs=1e-6
    )
    assert np.all(ours[:, 0] <= ours[:, 2]) and np.all(ours[:, 1] <= ours[:, 3])
    assert ours.min() >= 0.0 and ours[:, 2].max() <= 159 and ours[:, 3].max() <= 119
    # The processor scores a box by its best token anywhere in the prompt; ours by the query's tokens.
    assert all(r.score <= p + 1e-6 for r, p in zip(raw, ref["scores"].tolist(), strict=True))
    assert {d.query for d in dets} <= {"red cup", "banana"}
    assert {d.label for d in dets} <= {"red_cup", "banana"}  # "red cup" names one object of the world
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)


def test_thresholds_keep_exactly_the_boxes_above_them(detector, tiny_model):
    frame = _frame(1.0)
    everything = detector.detect(frame, ["cup"])
    cut = float(np.median([d.score for d in everything]))
    strict = GroundingDinoDetector(str(tiny_model), box_threshold=cut, text_threshold=0.0, device="cpu")
    kept = strict.detect(frame, ["cup"])
    assert 0 < len(kept) < len(everything)
    assert sorted(d.score for d in kept) == pytest.approx(
        sorted(d.score for d in everything if d.score >= cut)
    )
    assert all(d.label == "cup" and d.query == "cup" for d in kept)  # no world objects: the query labels it
    assert strict.last_latency_ms is not None and strict.last_latency_ms > 0


def test_decoding_grounds_the_whole_phrase():
    # Tokens: [CLS] red cup . cup . [SEP]: queries "red cup" (1..3) and "cup" (4..5).
    spans = [(1, 3), (4, 5)]

    def logit(p):
        return np.log(p / (1 - p))

    logits = np.full((3, 8), logit(0.01))
    logits[0, [1, 2]] = logit(0.9), logit(0.8)  # box 0: "red" and "cup" both grounded -> red cup
    logits[0, 4] = logit(0.5)
    logits[1, 2], logits[1, 4] = logit(0.9), logit(0.7)  # box 1: "cup" but not "red" -> cup
    logits[2, 4] = logit(0.3)  # box 2: weak "cup", under the box threshold
    boxes = np.array([[0.5, 0.5, 0.2, 0.4], [0.25, 0.75, 0.1, 0.1], [0.5, 0.5, 1.0, 1.0]])
    raw = decode(logits, boxes, spans, 200, 100, box_threshold=0.35, text_threshold=0.25)
    assert [(r.query_index, round(r.score, 6)) for r in raw] == [(0, 0.9), (1, 0.7)]
    # (0.5 - 0.1) * 200 - 0.5 = 79.5 ... (0.5 + 0.2) * 100 - 0.5 = 69.5
    assert raw[0].box_xyxy == pytest.approx((79.5, 29.5, 119.5, 69.5))
    # A full-image box is clipped to the extreme pixel centres.
    raw = decode(logits, boxes, spans, 200, 100, box_threshold=0.2, text_threshold=0.25)
    assert raw[2].box_xyxy == pytest.approx((0.0, 0.0, 199.0, 99.0))


def test_query_to_label():
    assert label_for("red cup", OBJECTS) == "red_cup"
    assert label_for("the green mug", OBJECTS) == "green_cup"
    assert label_for("cup", OBJECTS) == "cup"  # two cups: the query itself
    assert label_for("Screw Driver", OBJECTS) == "screw_driver"


def test_survey_without_queries_asks_for_every_known_object(detector):
    dets = detector.detect(_frame(2.0), [])
    assert {d.query for d in dets} <= {"red cup", "green cup", "yellow banana"}
    assert len(dets) == 30


def test_a_missing_model_says_where_to_put_it(tmp_path):
    with pytest.raises(
        UnavailableError, match=r"does not exist.*huggingface-cli download.*models/grounding-dino"
    ):
        GroundingDinoDetector(str(tmp_path / "nope"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(UnavailableError, match="has no config.json"):
        GroundingDinoDetector(str(tmp_path / "empty"))


def test_threaded_detector_never_makes_the_caller_wait(detector):
    results = []
    with ThreadedDetector(detector, on_result=results.append) as threaded:
        first = _frame(0.0)
        t0 = time.perf_counter()
        assert threaded.detect(first, ["red cup"]) == []  # nothing finished yet
        assert time.perf_counter() - t0 < 0.05
        got, frames_sent, deadline = [], 1, time.monotonic() + 60.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
            t1 = time.perf_counter()
            got = threaded.detect(_frame(0.1 * frames_sent), ["red cup"])
            assert time.perf_counter() - t1 < 0.05  # even while the worker is mid-inference
            frames_sent += 1
        assert got, "the worker gave no result within 60 s"
        assert len(got) == 30 and all(d.query == "red cup" for d in got)
        # Boxes belong to the frame they were computed on: the first one, or (a fast CPU finishes a frame
        # between two polls) a later frame that replaced it before it was handed out.
        (info,) = results
        assert info["frame_t"] == threaded.result_frame.t and info["n"] == 30 and info["latency_ms"] > 0
        assert threaded.result_frame is first or threaded.result_frame.t < 0.1 * frames_sent
    assert not threaded._thread.is_alive()


def test_queries_beyond_the_text_limit_go_in_several_passes(detector):
    # The tiny model reads 32 tokens (the released ones 256): 12 two-word queries need 36 + 2.
    queries = [
        f"{c} cup"
        for c in (
            "red",
            "green",
            "blue",
            "yellow",
            "orange",
            "purple",
            "pink",
            "black",
            "white",
            "gray",
            "brown",
            "cyan",
        )
    ]
    chunks = detector._chunks(queries)
    assert len(chunks) == 2 and sum(chunks, []) == queries
    dets = detector.detect(_frame(3.0), queries)
    assert len(dets) == 60  # every box of both passes
    assert {d.query for d in dets} <= set(queries)


def test_a_failing_frame_is_reported_and_the_worker_goes_on(detector):
    from dronevla_cli.perception.threaded import TimedDetector

    too_long = " ".join(["cup"] * 40)  # more tokens than the tiny model's 32: the model refuses it
    infos = []
    with ThreadedDetector(detector, on_result=infos.append) as threaded:
        deadline = time.monotonic() + 60.0
        while not infos and time.monotonic() < deadline:
            threaded.detect(_frame(0.0), [too_long])
            time.sleep(0.02)
        assert infos and "longer than the model's 32-token text limit" in infos[0]["error"]
        assert threaded.errors >= 1 and threaded._thread.is_alive()  # one per failed frame
        got, deadline = [], time.monotonic() + 60.0
        while not got and time.monotonic() < deadline:
            got = threaded.detect(_frame(0.5), ["banana"])
            time.sleep(0.02)
        assert len(got) == 30  # the next frame is detected as usual
    timed = TimedDetector(detector, on_result=infos.append)
    assert timed.detect(_frame(1.0), [too_long]) == [] and timed.errors == 1 and "error" in infos[-1]
    assert len(timed.detect(_frame(1.0), ["banana"])) == 30 and infos[-1]["latency_ms"] > 0
