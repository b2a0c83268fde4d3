"""Grounding DINO open-vocabulary detector (transformers' zero-shot object detection).

    det = GroundingDinoDetector("models/grounding-dino-tiny")      # or a hub id, e.g. the default
    detections = det.detect(frame, ["red cup"])                    # prompt "red cup ."

The model is loaded with `AutoProcessor` + `AutoModelForZeroShotObjectDetection` from a local folder
or a Hugging Face hub id (cached, or downloaded when online), on CUDA in fp16 when there is a GPU.
Our own decoding turns its per-token logits into detections: a box answers a query when every
token of the query scores at least `text_threshold` (the whole phrase is grounded, so "red cup"
is not a green cup that only lights up "cup"), and its score, the query's best token, is at least
`box_threshold`. Boxes come back in pixel coordinates with pixel centres at integers (OpenCV, as
the oracle's); the label is the world's object that the query names when exactly one does,
else the query itself with underscores.

It takes hundreds of milliseconds per frame even on a GPU-less ground station's best day: wrap it
in `ThreadedDetector` so the control loop never waits for it.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronevla_cli.config import PROJECT_ROOT
from dronevla_cli.perception.errors import UnavailableError
from dronevla_cli.perception.oracle import describe, query_matches
from dronevla_cli.types import Detection, Frame, ObjectInfo

DEFAULT_MODEL = "IDEA-Research/grounding-dino-tiny"
MODELS_DIR = PROJECT_ROOT / "models"
_HOW_TO_GET = (
    "download it once with `huggingface-cli download IDEA-Research/grounding-dino-tiny --local-dir "
    "models/grounding-dino-tiny` and pass --detector-model models/grounding-dino-tiny "
    "(or set perception.detector.model in the config)"
)


def build_prompt(queries: list[str]) -> str:
    """The prompt Grounding DINO expects: lowercase phrases, each ended by " ." ("red cup . person .")."""
    return " ".join(f"{q.strip().lower()} ." for q in queries)


def query_token_spans(tokenizer, queries: list[str]) -> list[tuple[int, int]]:
    """[start, end) token positions of each query inside the tokenized `build_prompt(queries)`.

    BERT's word-piece tokenizer splits on whitespace and punctuation first, so the prompt's tokens
    are [CLS], each query's own tokens followed by ".", then [SEP].
    """
    spans, pos = [], 1  # after [CLS]
    for q in queries:
        n = len(tokenizer(q.strip().lower(), add_special_tokens=False)["input_ids"])
        spans.append((pos, pos + n))
        pos += n + 1  # the " ." separator
    return spans


@dataclass(frozen=True)
class RawBox:
    """One decoded box before labelling: pixel box, score and the index of the query it answers."""

    box_xyxy: tuple[float, float, float, float]
    score: float
    query_index: int


def decode(
    logits: np.ndarray,
    boxes_cxcywh: np.ndarray,
    spans: list[tuple[int, int]],
    width: int,
    height: int,
    box_threshold: float,
    text_threshold: float,
) -> list[RawBox]:
    """Boxes from one image's raw outputs: `logits` (n_boxes, n_tokens), boxes normalised (cx, cy, w, h).

    A box answers query i when every token in `spans[i]` has sigmoid(logit) >= `text_threshold`;
    among the queries it answers it takes the one with the best mean token probability, and it is
    kept when that query's best token probability (its score) is >= `box_threshold`.
    """
    probs = 1.0 / (1.0 + np.exp(-np.asarray(logits, dtype=np.float64)))
    out: list[RawBox] = []
    for b in range(probs.shape[0]):
        best, best_mean = None, -1.0
        for i, (s, e) in enumerate(spans):
            p = probs[b, s:e]
            if len(p) and p.min() >= text_threshold and p.mean() > best_mean:
                best, best_mean = i, float(p.mean())
        if best is None:
            continue
        s, e = spans[best]
        score = float(probs[b, s:e].max())
        if score < box_threshold:
            continue
        cx, cy, w, h = (float(c) for c in boxes_cxcywh[b])
        # Normalised image coordinates put pixel i's centre at (i + 0.5) / W; ours put it at i.
        x0 = np.clip((cx - 0.5 * w) * width - 0.5, 0.0, width - 1.0)
        x1 = np.clip((cx + 0.5 * w) * width - 0.5, 0.0, width - 1.0)
        y0 = np.clip((cy - 0.5 * h) * height - 0.5, 0.0, height - 1.0)
        y1 = np.clip((cy + 0.5 * h) * height - 0.5, 0.0, height - 1.0)
        out.append(RawBox((float(x0), float(y0), float(x1), float(y1)), score, best))
    return out


def tiny_config():
    """A 1.4 M-parameter GroundingDinoConfig (2-stage Swin, 1-layer BERT) for random-weight tests and
    benchmarks on machines without the released weights; the real model comes from `_load`."""
    from transformers import BertConfig, GroundingDinoConfig, SwinConfig

    swin = SwinConfig(image_size=224, patch_size=4, embed_dim=16, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1],
                      window_size=7, out_features=["stage2", "stage3", "stage4"])  # fmt: skip
    bert = BertConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)
    return GroundingDinoConfig(
        backbone_config=swin, text_config=bert, d_model=32, encoder_layers=1, decoder_layers=2,
        encoder_ffn_dim=64, decoder_ffn_dim=64, encoder_attention_heads=2, decoder_attention_heads=2,
        num_queries=30, encoder_n_points=2, decoder_n_points=2, max_text_len=32,
    )  # fmt: skip


def label_for(query: str, objects: tuple[ObjectInfo, ...]) -> str:
    """Our label for a detection of `query`: the one known object it names, else the query as a label."""
    named = [o for o in objects if query_matches(query, o)]
    if len(named) == 1:
        return named[0].name
    return "_".join(query.strip().lower().split())


def _load(model: str, device: str | None):
    local = Path(model).expanduser()
    # "models/x" could be a hub id too: a name whose parent folder exists here is taken as a path.
    if local.exists() or model.startswith((".", "/", "~")) or model.count("/") != 1 or local.parent.is_dir():
        if not (local / "config.json").is_file():
            where = "does not exist" if not local.exists() else "has no config.json"
            raise UnavailableError(f"Grounding DINO model folder {local} {where}; {_HOW_TO_GET}")
        attempts = [(str(local), {})]
    else:
        # A hub id: the local cache first, then (unless HF_HUB_OFFLINE) a download.
        attempts = [(model, {"local_files_only": True})]
        if os.environ.get("HF_HUB_OFFLINE", "").strip().lower() not in ("1", "true", "yes"):
            attempts.append((model, {}))
    try:  # after the path checks: a wrong path is reported without the seconds these imports take
        import torch
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor
    except ImportError as exc:
        raise UnavailableError(
            f"Grounding DINO needs torch and transformers ({exc.name} is missing): "
            "pip install 'dronevla[perception]'"
        ) from None
    problem = ""
    for source, kwargs in attempts:
        try:
            processor = AutoProcessor.from_pretrained(source, **kwargs)
            net = AutoModelForZeroShotObjectDetection.from_pretrained(source, **kwargs)
            break
        except (OSError, ValueError) as exc:
            problem = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    else:
        raise UnavailableError(f"cannot load Grounding DINO from {model!r} ({problem}); {_HOW_TO_GET}")
    if device is None:
        device = "cuda" if torch.cuda.is_available() else "cpu"
    dtype = torch.float16 if device.startswith("cuda") else torch.float32
    net = net.to(device=device, dtype=dtype).eval()
    return processor, net, device, dtype


class GroundingDinoDetector:
    """`Detector` on Grounding DINO; `objects` (the world's, when known) name the labels.

    With no queries (a survey's inventory) it asks for every object it knows by `describe()`.
    `last_latency_ms` is the last call's inference time.
    """

    def __init__(
        self,
        model: str = DEFAULT_MODEL,
        box_threshold: float = 0.35,
        text_threshold: float = 0.25,
        device: str | None = None,
        objects: tuple[ObjectInfo, ...] = (),
    ) -> None:
        self.model_name = model
        self.box_threshold = box_threshold
        self.text_threshold = text_threshold
        self.objects = tuple(objects)
        self.processor, self.model, self.device, self.dtype = _load(model, device)
        self.last_latency_ms: float | None = None

    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]:
        """Detections for the queries in `frame.rgb`, best score first.

        Queries that do not fit the model's text length together (`max_text_len` tokens, 256 for
        the released models) go in several passes.
        """
        objects = frame.objects or self.objects
        if not queries:
            queries = list(dict.fromkeys(describe(o) for o in objects))
            if not queries:
                return []
        t0 = time.perf_counter()
        dets: list[Detection] = []
        for chunk in self._chunks(queries):
            dets.extend(self._detect_once(frame, chunk, objects))
        self.last_latency_ms = 1e3 * (time.perf_counter() - t0)
        dets.sort(key=lambda d: d.score, reverse=True)
        return dets

    def _chunks(self, queries: list[str]) -> list[list[str]]:
        limit = int(getattr(self.model.config, "max_text_len", 256)) - 2  # [CLS] and [SEP]
        chunks: list[list[str]] = [[]]
        used = 0
        for q in queries:
            n = len(self.processor.tokenizer(q.strip().lower(), add_special_tokens=False)["input_ids"]) + 1
            if n > limit:
                raise ValueError(f"query {q!r} is longer than the model's {limit + 2}-token text limit")
            if used + n > limit:
                chunks.append([])
                used = 0
            chunks[-1].append(q)
            used += n
        return chunks

    def _detect_once(
        self, frame: Frame, queries: list[str], objects: tuple[ObjectInfo, ...]
    ) -> list[Detection]:
        import torch
        from PIL import Image

        prompt = build_prompt(queries)
        inputs = self.processor(images=Image.fromarray(frame.rgb), text=prompt, return_tensors="pt")
        inputs = {k: v.to(self.device) for k, v in inputs.items()}
        if self.dtype != torch.float32:
            inputs["pixel_values"] = inputs["pixel_values"].to(self.dtype)
        with torch.inference_mode():
            out = self.model(**inputs)
        logits = out.logits[0].float().cpu().numpy()
        boxes = out.pred_boxes[0].float().cpu().numpy()
        spans = query_token_spans(self.processor.tokenizer, queries)
        n_tokens = int(inputs["input_ids"].shape[1])
        if spans and spans[-1][1] + 2 != n_tokens:
            raise RuntimeError(
                f"prompt {prompt!r} tokenized into {n_tokens} tokens, not as the queries add up"
            )
        h, w = frame.rgb.shape[:2]
        raw = decode(logits, boxes, spans, w, h, self.box_threshold, self.text_threshold)
        return [
            Detection(r.box_xyxy, r.score, label_for(queries[r.query_index], objects), queries[r.query_index])
            for r in raw
        ]
