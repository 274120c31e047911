"""Curation: the split, the calibration parts, the queues, the training sets and their status."""
