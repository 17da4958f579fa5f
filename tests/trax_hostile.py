"""A TraX tracker that misbehaves as its first argument says (tests/test_trackers_hostile.py):
good (echoes the initial polygon), exits (status 3 on frame 2), hangs (sleeps on frame 2,
with a child process that sleeps too), noisy (prints garbage to stdout and stderr, then
tracks), garbles (writes a partial line to its TraX stream on frame 2), silent (never
answers the handshake). Its pid, and its child's, go to files in $HOSTILE_PIDS."""

import os
import subprocess
import sys
import time
from pathlib import Path


def note_pid(pid):
    folder = os.environ.get("HOSTILE_PIDS")
    if folder:
        (Path(folder) / f"{pid}.pid").write_text(str(pid))


def main(mode):
    note_pid(os.getpid())
    if mode == "silent":
        time.sleep(3600)
    import trax
    import trax.server

    server = trax.server.Server([trax.Region.POLYGON], [trax.Image.PATH, trax.Image.MEMORY])
    region, frame = None, 0
    while True:
        request = server.wait()
        if request.type == trax.TraxStatus.QUIT:
            return 0
        if request.type == trax.TraxStatus.INITIALIZE:
            region, frame = request.objects[0][0], 0
            server.status([(region, {})])
            continue
        frame += 1
        if frame == 2 and mode == "exits":
            os._exit(3)
        if frame == 2 and mode == "hangs":
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(3600)"])
            note_pid(child.pid)
            time.sleep(3600)
        if frame == 2 and mode == "garbles":
            os.write(int(os.environ["TRAX_OUT"]), b"@@TRAX:sta")
            time.sleep(3600)
        if mode == "noisy":
            print("garbage on stdout @@TRAX:nonsense", flush=True)
            print("more garbage", file=sys.stderr, flush=True)
        server.status([(region, {})])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
