"""Launching with a grasp policy that cannot be built: one clear error before anything flies."""

from __future__ import annotations

import pytest


def test_bf16_runtime_without_a_compiler_is_one_clear_launch_error():
    import torch._inductor.config

    from dronevla_cli.config import load_platform
    from dronevla_cli.mission.launch import LaunchError, _with_policy

    platform, _ = load_platform()
    per = platform.perception
    # A threshold of its own: the factory's model cache cannot hand back a model built before.
    policy = per.grasp_policy.model_copy(update={"runtime": "torch-bf16", "threshold": 0.4321})
    fast = platform.model_copy(update={"perception": per.model_copy(update={"grasp_policy": policy})})
    # No C++ compiler: found before any tracing (nothing is compiled, no CPU probe is run).
    with torch._inductor.config.patch({"cpp.cxx": ("/nonexistent/g++",)}), pytest.raises(LaunchError) as err:
        _with_policy(fast, "vla")
    assert "cannot load the TinyVLA grasp policy" in str(err.value)
    assert "needs a C++ compiler" in str(err.value) and "runtime torch" in str(err.value)
