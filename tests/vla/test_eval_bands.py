"""`vla eval`'s bands by margin to the zone's edge: precision, recall and the always-Open baseline."""

from __future__ import annotations

import numpy as np
import pytest

from dronevla_cli.vla.evaluate import by_margin


def test_bands_within_2_cm_of_the_edge_score_each_side():
    margin = np.array([-0.015, -0.015, -0.005, 0.003, 0.004, 0.008, 0.015, 0.015, 0.03, -0.1])
    y = margin >= 0
    pred = np.array([0, 1, 0, 0, 1, 1, 1, 1, 1, 0], dtype=bool)  # one early, one missed Close at the edge
    bands = by_margin(pred, y, margin)
    assert list(bands) == ["outside by >= 5 cm", "outside by 1-2 cm", "outside by 0-1 cm", "inside by 0-1 cm",
                           "inside by 1-2 cm", "inside by >= 2 cm", "within 2 cm of the edge"]  # fmt: skip
    out12, in01 = bands["outside by 1-2 cm"], bands["inside by 0-1 cm"]
    assert out12 == {"frames": 2, "accuracy": 0.5, "precision_close": 0.0, "recall_close": None,
                     "close_frames": 0, "always_open_accuracy": 1.0}  # fmt: skip
    assert in01["frames"] == 3 and in01["accuracy"] == pytest.approx(2 / 3)
    assert in01["precision_close"] == 1.0 and in01["recall_close"] == pytest.approx(2 / 3)
    assert in01["always_open_accuracy"] == 0.0
    edge = bands["within 2 cm of the edge"]
    assert edge["frames"] == 8 and edge["accuracy"] == pytest.approx(6 / 8)
    assert edge["precision_close"] == pytest.approx(4 / 5) and edge["recall_close"] == pytest.approx(4 / 5)
