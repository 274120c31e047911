"""Labels: the store (label events), files in and out, the outside formats, annotator agreement."""
