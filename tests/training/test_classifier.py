"""`GoNoGoClassifier`: uint8 RGB images of any size in, probabilities of GO out."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from training.inference import load_classifier


def test_predict_go_resizes_any_input_size(tiny_run: Path) -> None:
    clf = load_classifier(tiny_run, "fc-R", device="cpu")
    rng = np.random.default_rng(0)
    big = rng.integers(0, 256, (3, 128, 128, 3), dtype=np.uint8)
    small = np.stack([cv2.resize(im, (32, 32), interpolation=cv2.INTER_AREA) for im in big])
    assert np.allclose(clf.predict_go(big), clf.predict_go(small), atol=1e-5)
    assert clf.predict_go(big[0]).shape == (1,)
