"""Precompile the benchmarks' CUDA kernels on a host without a GPU, into a Warp kernel cache a GPU host can reuse.

A fresh GPU machine spends ~330 s of its first frame compiling CUDA (most of it `crowdrise.kernels.state_machine`,
~350 s here); the lent device machines are held for minutes at a time. Warp compiles CUDA with NVRTC, which needs
no GPU, so this script runs the rise and soak benchmarks for a few frames on the CPU (that creates every Warp
module and generic-kernel overload they launch), then compiles each module that was loaded for ``sm_<arch>`` into
OUTDIR, laid out like Warp's kernel cache (``<module>_<hash>/<module>_<hash>.sm90.cubin`` and ``.meta``)::

    python benchmarks/precompile_cuda.py OUTDIR [--arch 90] [--ptx]

On the GPU host: copy OUTDIR to ``$WARP_CACHE_PATH/<warp version>/`` and run with ``warp.config.cuda_output =
"cubin"`` (Warp picks PTX when the driver is at least as new as its NVRTC), so the modules load as "(cached)".
A module whose source or options differ (another commit, another Warp) gets a new hash and compiles as usual.

Status (2026-12-21): builds 14 modules, 1.1 MB compressed, in ~6 min on 2 cores; not yet loaded on a GPU (no
device machine could be started in the session that wrote it).
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import warp as wp


def _run_script(path: str, args: list[str]) -> None:
    argv = sys.argv
    sys.argv = [path, *args]
    try:
        runpy.run_path(path, run_name="__main__")
    except SystemExit:
        pass  # soak.py exits 1 when its short workload has no falls: expected here
    finally:
        sys.argv = argv


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir")
    ap.add_argument("--arch", type=int, default=90, help="CUDA compute capability (90: H100 and H200)")
    ap.add_argument("--ptx", action="store_true", help="also write PTX at Warp's default PTX arch")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    out = os.path.abspath(args.outdir)
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    os.chdir(here)
    _run_script("rise_success.py", ["--trials", "4", "--seconds", "0.1", "--device", "cpu"])
    _run_script("soak.py", ["--characters", "4", "--minutes", "0.002", "--device", "cpu"])

    from warp._src import context  # Warp's module registry and NVRTC arch list are not public API

    modules = [m for m in context.user_modules.values() if m.kernels and m.execs]
    ptx_arch = min(args.arch, context.runtime.default_ptx_arch)
    print(f"precompile.modules {len(modules)}")

    def compile_one(m) -> str:
        t = time.perf_counter()
        d = os.path.join(out, m.get_module_identifier(block_dim=m.options["block_dim"]))
        m._compile(None, d, output_arch=args.arch, use_ptx=False)
        if args.ptx:
            m._compile(None, d, output_arch=ptx_arch, use_ptx=True)
        for f in os.listdir(d):
            if f.endswith((".cu", ".cpp")):
                os.remove(os.path.join(d, f))  # sources are not needed to load
        return f"precompile.{m.name}.s {time.perf_counter() - t:.1f}"

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, args.threads)) as ex:
        for line in ex.map(compile_one, modules):
            print(line, flush=True)
    print(f"precompile.wall_s {time.perf_counter() - t0:.1f}")
    print(f"precompile.warp {wp.__version__}")


if __name__ == "__main__":
    main()
