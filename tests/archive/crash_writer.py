"""Subprocess of test_atomic: writes many batches to a run and gets killed with SIGKILL.

usage: crash_writer.py ROOT RUN_ID N_BATCHES [hang-before-rename K]
Prints "committed B" after each committed batch; with ``hang-before-rename K`` it stops
forever between writing batch K's temp file and renaming it, after printing "temp-written".
"""

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from aiea_service.archive import RunWriter  # noqa: E402
from tests.archive.helpers import batch  # noqa: E402


def main() -> None:
    root, run_id, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    hang_at = int(sys.argv[5]) if len(sys.argv) > 5 and sys.argv[4] == "hang-before-rename" else None
    w = RunWriter.open(run_id, root=root, lease_s=600)
    w.set_status("running")
    real_replace = os.replace
    for b in range(n):
        if b == hang_at:
            def hang(src, dst, *a, **k):
                if str(dst).endswith(".parquet"):
                    print("temp-written", flush=True)
                    time.sleep(3600)
                return real_replace(src, dst, *a, **k)

            os.replace = hang
        w.write_evaluations(batch(b, t=60))
        print(f"committed {b}", flush=True)
    print("done", flush=True)
    time.sleep(3600)  # keep the lease held until killed


if __name__ == "__main__":
    main()
