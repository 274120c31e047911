"""`gonogo-map live`: a trained model run on a robot's stream of camera and odometry messages, as it drives.

- :mod:`costmap.live.messages`: the small interface: a source yields camera / motion messages, a sink receives
  predictions, costmaps and a summary;
- :mod:`costmap.live.sources`: bags and MCAP files (followed while written) as sources;
- :mod:`costmap.live.model`: an exported model file or a run folder, with its input contract;
- :mod:`costmap.live.runner`: sampling, crop, classification and the growing costmap (:mod:`costmap.live.grow`);
- :mod:`costmap.live.sinks`: the map folder (map_server files, predictions with latency) and an MCAP for Foxglove;
- :mod:`costmap.live.folder`: the whole command as one call.
"""
