"""Latency of the semantic intent path per prompt, against the rule-based parser as the baseline.

    .venv/bin/python benchmarks/bench_intent.py            # from the repository root; ~20-40 s

Uses the prompt set of tests/mission/intent_prompts.yaml over the lab world's seed-3 layout. Prints
the model's load time (import + weights, paid once per process, only by prompts that need it) and a
markdown table per stage: mean / p95 / max wall time per prompt, and the ratio to the rule-based
parser (`intent.parse_prompt`, the vertical slice's fast path).

Stages: rule-based parse alone; parse into a task queue; queue + matching for the prompts that
names decide (no model); queue + matching for the prompts that need the model (embeddings cached
for the objects' phrases after the first prompt, as in a mission).
"""

from __future__ import annotations

import contextlib
import statistics
import subprocess
import sys
import time
from pathlib import Path as FsPath

import numpy as np
import yaml

sys.path.insert(0, str(FsPath(__file__).resolve().parents[1]))

from dronevla_cli.config import PROJECT_ROOT, WorldSpec, load_yaml_model  # noqa: E402
from dronevla_cli.intent.grammar import IntentError, parse_prompt  # noqa: E402
from dronevla_cli.intent.plan import parse_plan  # noqa: E402
from dronevla_cli.intent.resolve import Scene, needs_matcher, resolve_queue, seen_from_layout  # noqa: E402
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.sim.layout import sample_layout  # noqa: E402

REPEATS = 5


def _time(fn, repeats: int = REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _rule(prompt: str) -> None:
    with contextlib.suppress(IntentError):
        parse_prompt(prompt)


def main() -> None:
    data = yaml.safe_load((PROJECT_ROOT / "tests" / "mission" / "intent_prompts.yaml").read_text())
    prompts = [p for p, _ in data["prompts"]]
    world = load_yaml_model(CONFIG_DIR / "worlds" / "lab.yaml", WorldSpec)
    layout = sample_layout(world, np.random.default_rng(data["seed"]).spawn(3)[0])
    seen = seen_from_layout(world, layout)
    scene = Scene(tuple(layout.person_xy), tuple(world.table.center_m))

    # Start-up: a plain prompt must not import the model's stack (checked in a fresh interpreter).
    code = "\n".join([
        "import sys, time",
        "t = time.perf_counter()",
        "import dronevla_cli.cli",
        "from dronevla_cli.config import WorldSpec, load_yaml_model",
        "from dronevla_cli.resources import shipped_world",
        "from dronevla_cli.intent.preflight import plan_tasks",
        "w = load_yaml_model(shipped_world('lab'), WorldSpec)",
        "assert plan_tasks('bring me the red cup', w) is None",
        "ms = round((time.perf_counter() - t) * 1e3)",
        "print(ms, 'sentence_transformers' in sys.modules, 'torch' in sys.modules)",
    ])  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    start_ms, st_loaded, torch_loaded = out.stdout.split()
    print(f"start-up, a plain prompt: import the CLI + plan it = {start_ms} ms; "
          f"sentence_transformers imported: "
          f"{st_loaded}, torch imported: {torch_loaded}")  # fmt: skip

    t0 = time.perf_counter()
    from dronevla_cli.intent.semantic import shared_matcher

    matcher = shared_matcher()
    matcher.load()
    load_s = time.perf_counter() - t0
    semantic = [p for p in prompts if needs_matcher(parse_plan(p), world)]
    names = [p for p in prompts if p not in semantic]
    t0 = time.perf_counter()
    first = resolve_queue(parse_plan(semantic[0]), seen, scene, matcher)  # embeds every object phrase once
    first_ms = (time.perf_counter() - t0) * 1e3
    assert first

    object_cache = dict(matcher.cache)  # the objects' phrases: embedded once per mission

    def semantic_uncached(p: str) -> None:
        matcher.cache = dict(object_cache)  # the request's own text is encoded afresh every time
        resolve_queue(parse_plan(p), seen, scene, matcher)

    def names_only(p: str) -> None:
        resolve_queue(parse_plan(p), seen, scene, matcher)

    rows = [
        ("rule-based parse_prompt (baseline)", prompts, _rule),
        ("parse_plan", prompts, parse_plan),
        ("queue + match, names decide", names, names_only),
        ("queue + match, semantic model", semantic, semantic_uncached),
    ]
    base = None
    print(f"model load (sentence-transformers import + all-MiniLM-L6-v2 weights): {load_s:.2f} s")
    print(f"first semantic prompt (also embeds every phrase of the {len(seen)} objects): {first_ms:.1f} ms")
    print(f"prompts: {len(prompts)} ({len(names)} decided by names, {len(semantic)} by the model); "
          f"best of {REPEATS} per prompt\n")  # fmt: skip
    print("| stage | prompts | mean ms | p95 ms | max ms | x baseline (mean) |")
    print("|---|---|---|---|---|---|")
    for name, ps, fn in rows:
        ms = [_time(lambda p=p, fn=fn: fn(p)) for p in ps]
        mean = statistics.fmean(ms)
        base = base or mean
        p95 = float(np.percentile(ms, 95))
        print(f"| {name} | {len(ps)} | {mean:.3f} | {p95:.3f} | {max(ms):.3f} | {mean / base:.0f}x |")


if __name__ == "__main__":
    main()
