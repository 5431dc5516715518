"""The determinism tests (marker ``determinism``: the golden recordings, same-seed runs, the canonical
quaternion) under every OpenBLAS kernel this CPU can run, each in a child process started with
``OPENBLAS_CORETYPE`` set (OpenBLAS reads it once, when it loads). A result that depends on how a kernel
rounds (a sign of a quaternion taken from rounding noise, an iterative solver stopped short of its minimum)
passes on the kernel the goldens were recorded with and fails here. docs/determinism.md says which figures
are bit for bit across machines and which only within a stated tolerance.

Kernels: the FMA ones (SkylakeX with AVX-512, Haswell, which OpenBLAS also runs for Zen), the AVX one
without FMA (Sandybridge, also what it runs for the Bulldozer family), an SSE one (Nehalem), and none set
(OpenBLAS's own choice for this CPU). A kernel whose instructions this CPU lacks is skipped, named.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# kernel -> the CPU flags (/proc/cpuinfo) its code needs
KERNELS = {
    "SkylakeX": {"avx512f", "avx512dq", "avx512bw", "avx512vl", "fma"},
    "Haswell": {"avx2", "fma"},
    "Zen": {"avx2", "fma"},
    "Sandybridge": {"avx"},
    "Nehalem": {"sse4_2"},
    None: set(),
}


def cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8")
    except OSError:
        return set()
    match = re.search(r"^flags\s*:(.*)$", text, re.MULTILINE)
    return set(match.group(1).split()) if match else set()


def child_env(kernel):
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    return env


def kernel_in_use(env) -> str:
    code = "import numpy, threadpoolctl; print([i['architecture'] for i in threadpoolctl.threadpool_info() " \
           "if i['internal_api'] == 'openblas'][0])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         encoding="utf-8", timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.parametrize("kernel", list(KERNELS), ids=lambda k: k or "unset")
def test_determinism_tests_pass_under_the_blas_kernel(kernel):
    missing = KERNELS[kernel] - cpu_flags()
    if kernel is not None and missing:
        pytest.skip(f"this CPU cannot run OpenBLAS's {kernel} kernel (no {', '.join(sorted(missing))})")
    env = child_env(kernel)
    if kernel is not None:   # the variable took effect (Zen runs the Haswell kernel)
        assert kernel_in_use(env) == {"Zen": "Haswell"}.get(kernel, kernel)
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "determinism", str(ROOT / "tests")],
        cwd=ROOT, env=env, capture_output=True, text=True, encoding="utf-8", timeout=900)
    tail = "\n".join(result.stdout.splitlines()[-30:])
    assert result.returncode == 0, f"OPENBLAS_CORETYPE={kernel}:\n{tail}\n{result.stderr[-2000:]}"
    passed = re.search(r"(\d+) passed", tail)
    assert passed and int(passed.group(1)) >= 9 and "skipped" not in tail, tail
