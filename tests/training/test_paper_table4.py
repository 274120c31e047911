"""The paper's Table IV as printed, and the variant of ours each of its rows maps to."""

from __future__ import annotations

import pytest

from training.paper_table4 import NO_PAPER_ROW, PAPER_ACCURACY, PAPER_ROW_OF, PAPER_TABLE4
from training.variants import CANONICAL_VARIANTS


def test_paper_table4_is_the_papers_table_in_full() -> None:
    assert len(PAPER_TABLE4) == 15
    rows = {(r.group, r.model): r for r in PAPER_TABLE4}
    anogan_rd = rows[("AnoGAN", "R+D")]
    assert (anogan_rd.accuracy_pct, anogan_rd.recall_pct, anogan_rd.precision_pct, anogan_rd.f1_pct,
            anogan_rd.hz, anogan_rd.mb) == (60.00, 72.25, 58.03, 64.36, 0.125, 323)
    r152 = rows[("ResNet (ImageNet features + trained FC)", "ResNet 152")]
    assert (r152.accuracy, r152.recall, r152.precision, r152.f1, r152.hz, r152.mb) == \
        (0.9225, 0.9475, 0.9023, 0.9244, 12.21, 1357)
    f = rows[("GONet near-unsupervised", "F")]
    assert (f.accuracy_pct, f.hz, f.mb) == (92.25, 329.37, 326)
    assert rows[("GONet unsupervised", "D")].hz == 102.381
    # mean F1 of the near-unsupervised group, a check sum over the seven rows as printed
    near = [r for r in PAPER_TABLE4 if r.group == "GONet near-unsupervised"]
    assert sum(r.f1_pct for r in near) == pytest.approx(85.10 + 91.86 + 92.49 + 91.81 + 93.24 + 93.25 + 94.33)


def test_every_table4_row_has_one_variant_and_trivial_has_none() -> None:
    assert sorted(map(id, PAPER_ROW_OF.values())) == sorted(map(id, PAPER_TABLE4))
    assert set(PAPER_ROW_OF) | set(NO_PAPER_ROW) == set(CANONICAL_VARIANTS)
    assert NO_PAPER_ROW == ("unsup-R-own", "unsup-D-own", "unsup-RD-own", "recon-mean", "recon-pca", "recon-nn",
                            "recon-mean-own", "recon-pca-own", "recon-nn-own", "trivial")  # ours: no Table IV row
    assert PAPER_ROW_OF["fc-DF"].model == "D+F" and PAPER_ROW_OF["fc-RF"].model == "R+F"
    assert PAPER_ROW_OF["resnet50"].model == "ResNet 50" and PAPER_ROW_OF["anogan-R"].group == "AnoGAN"
    assert PAPER_ACCURACY["fc-RDF"] == 0.9425 and "trivial" not in PAPER_ACCURACY
    assert PAPER_ROW_OF["fc-RDF"].value("recall_no_go") is None and PAPER_ROW_OF["fc-RDF"].value("auroc") is None
