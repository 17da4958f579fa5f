"""vsreplay: offline dataset-replay evaluator for contour trackers and visual servoing.

Subpackages
-----------
synth
    The world: camera model, poses, scene specs, targets, trajectories, the
    renderer, ground truth and the dataset format.
replay
    The evaluator (trackers, features, scoring, the servo twin).
reports
    HTML reports, recordings and gates.
"""

__version__ = "0.1.0"
