"""Reports: the self-contained HTML report (:mod:`.html`) and the CI gate (:mod:`.gate`).

The contact sheet of a dataset lives in :mod:`vsreplay.synth.sheet`.
"""
