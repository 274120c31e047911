"""The variants a run trains and scores, in the paper's Table IV order: each variant's folder, method family and
features. Every table of a run (:mod:`training.table4`, the sweeps' tables) lists its rows in this order."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VariantSpec:
    """One row of the paper's Table IV: the variant folder, its method family and its features."""

    variant: str
    method: str
    features: str


NEAR_UNSUPERVISED = "near-unsupervised"
UNSUPERVISED = "unsupervised"
ANOGAN = "AnoGAN"
RESNET = "ResNet"
TRIVIAL = "trivial"
RECONSTRUCTOR = "trivial reconstructor"  # training.baselines.reconstructors: the unsupervised rows' baselines

#: The paper's row order: AnoGAN R / D / R+D; ours unsupervised R / D / R+D (then their twins scored against each
#: building's own GO views, training.own_maps, and the trivial reconstructors they
#: are read against, which the paper does not have); ResNet-50, ResNet-152;
#: ours near-unsupervised R, D, F, R+D, D+F, R+F, R+D+F; then the trivial floor.
CANONICAL_ROWS: tuple[VariantSpec, ...] = (
    VariantSpec("anogan-R", ANOGAN, "R"),
    VariantSpec("anogan-D", ANOGAN, "D"),
    VariantSpec("anogan-RD", ANOGAN, "R+D"),
    VariantSpec("unsup-R", UNSUPERVISED, "R"),
    VariantSpec("unsup-D", UNSUPERVISED, "D"),
    VariantSpec("unsup-RD", UNSUPERVISED, "R+D"),
    VariantSpec("unsup-R-own", UNSUPERVISED, "R, against the building's own GO views"),
    VariantSpec("unsup-D-own", UNSUPERVISED, "D, against the building's own GO views"),
    VariantSpec("unsup-RD-own", UNSUPERVISED, "R+D, against the building's own GO views"),
    VariantSpec("recon-mean", RECONSTRUCTOR, "R_s, X' = mean GO image"),
    VariantSpec("recon-pca", RECONSTRUCTOR, "R_s, X' = PCA-k of the GO images"),
    VariantSpec("recon-nn", RECONSTRUCTOR, "R_s, X' = nearest train GO frame"),
    VariantSpec("recon-mean-own", RECONSTRUCTOR, "R_s, X' = mean GO image, against the building's own GO views"),
    VariantSpec("recon-pca-own", RECONSTRUCTOR, "R_s, X' = PCA-k, against the building's own GO views"),
    VariantSpec("recon-nn-own", RECONSTRUCTOR, "R_s, X' = nearest frame, against the building's own GO views"),
    VariantSpec("resnet50", RESNET, "ResNet-50 pool features"),
    VariantSpec("resnet152", RESNET, "ResNet-152 pool features"),
    VariantSpec("fc-R", NEAR_UNSUPERVISED, "R"),
    VariantSpec("fc-D", NEAR_UNSUPERVISED, "D"),
    VariantSpec("fc-F", NEAR_UNSUPERVISED, "F"),
    VariantSpec("fc-RD", NEAR_UNSUPERVISED, "R+D"),
    VariantSpec("fc-DF", NEAR_UNSUPERVISED, "D+F"),
    VariantSpec("fc-RF", NEAR_UNSUPERVISED, "R+F"),
    VariantSpec("fc-RDF", NEAR_UNSUPERVISED, "R+D+F"),
    VariantSpec("trivial", TRIVIAL, "16x16 thumbnail pixels"),
)
CANONICAL_VARIANTS: tuple[str, ...] = tuple(s.variant for s in CANONICAL_ROWS)
