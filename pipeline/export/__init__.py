"""`gonogo-data export`: the dataset in the formats other tools read (one module per format).

- ``hf``: a Hugging Face ``datasets`` folder (:mod:`pipeline.export.hf`)
- ``imagefolder``: ``split/class/*.png`` + ``metadata.csv`` (:mod:`pipeline.export.imagefolder`)
- ``labelstudio``: Label Studio tasks, predictions and labelling config (:mod:`pipeline.export.labelstudio`)
- ``cvat``: a CVAT for images 1.1 zip with tag annotations (:mod:`pipeline.export.cvat`)
- ``mcap``: one recording for Foxglove (:mod:`pipeline.export.foxglove`)

Which frames and labels every format holds is decided once, in :mod:`pipeline.export.select`.
"""
