"""The dataset directory: dataset.json and its lock, the recordings and frames manifests, the images."""
