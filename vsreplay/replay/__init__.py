"""The evaluator: trackers, visual features, scoring, the servo twin and the gate.

Not built yet (issue 3 and later); it will read datasets through
:mod:`vsreplay.synth.dataset`.
"""
