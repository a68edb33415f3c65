"""The loop processes run numpy's and scipy's BLAS on one thread (``runtime.realtime``)."""

import subprocess
import sys

PROBE = """
from threadpoolctl import threadpool_info
import numpy, scipy.linalg
from haptwin.runtime.realtime import single_threaded_blas
before = max(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
single_threaded_blas()
after = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
print(before, sorted(after))
"""


def test_a_loop_process_s_blas_pools_run_one_thread():
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "2"},  # a pool of two
    )
    assert out.returncode == 0, out.stderr
    before, after = out.stdout.split(" ", 1)
    assert int(before) == 2 and after.strip() == "[1]"
