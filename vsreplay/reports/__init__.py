"""Reports: HTML scorecards, rerun recordings, trajectory export.

Not built yet (issue 3 and later). The contact sheet of a dataset lives in
:mod:`vsreplay.synth.sheet`.
"""
