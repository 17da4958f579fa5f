"""The rendered servo's side work (the next step's sensor noise, the frames' PNG writing)
runs off the loop's thread, never while a frame renders (the render gets both cores)."""

import threading
import time

from vsreplay.dataset.writer import DatasetWriter
from vsreplay.servo import runs
from vsreplay.servo.spec import load_servo_spec
from vsreplay.synth.session import RenderSession


def test_side_work_runs_beside_the_loop_between_the_renders(tmp_path, monkeypatch):
    log = []  # (what, thread name, start, end)

    def logged(cls, name):
        real = getattr(cls, name)

        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                log.append((name, threading.current_thread().name, t0, time.perf_counter()))
        monkeypatch.setattr(cls, name, call)

    logged(RenderSession, "render")
    logged(RenderSession, "noise_fields")
    logged(DatasetWriter, "write_frame")
    spec, base = load_servo_spec("book-hybrid-rendered", ["control.max_steps=4"])
    result, _, _ = runs.run_to_folder(spec, base, tmp_path / "run")
    steps = len(result.t_s)
    main = threading.main_thread().name
    renders = [e for e in log if e[0] == "render"]
    side = [e for e in log if e[0] != "render" and e[1] != main]
    assert {e[1] for e in renders} == {main} and len(renders) == steps
    # only the first step's noise is drawn in the loop: nothing was there to draw it before
    assert [e[0] for e in log if e[0] != "render" and e[1] == main] == ["noise_fields"]
    assert sum(e[0] == "write_frame" for e in side) == steps
    assert sum(e[0] == "noise_fields" for e in side) >= steps - 1
    for r in renders:  # the render gets both cores
        assert all(e[3] <= r[2] or e[2] >= r[3] for e in side), "side work during a render"
