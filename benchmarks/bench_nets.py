"""Network inference speed and memory: every network, Table III sizes, eager vs fast paths.

For each network (small-cnn, small-lstm, ft-cnn, ft-lstm), frame size (160x120, 256x160,
752x480) and execution path, a fresh subprocess builds the network (random weights: speed
and memory do not depend on the values), prepares the path, then streams frames one at a
time (recurrent state carried, batch 1) and reports the median and best ms/frame (the best
frame shows what the hardware does when no other process takes the cores) and memory:

- ``eager``: PyTorch eager, fp32, contiguous (NCHW) tensors;
- ``eager-cl``: eager fp32 with channels_last tensors;
- ``fused-cl``: eager fp32, channels_last, on :func:`hdrvo_cli.nets.fuse.inference_copy`
  (BN folded, sub-pixel upsampling convs) -- what ``hdrvo enhance`` runs on a CPU;
- ``fused-cl-bf16``: the same under ``torch.autocast(cpu, bfloat16)`` (AMX where present) --
  ``hdrvo enhance --precision bf16``;
- ``ts-frozen``: the TorchScript export graph (fused, traced, frozen), channels_last;
- ``ort``: the ONNX export (fused) in ONNX Runtime (CPU provider, all graph optimizations).

Memory: ``peak`` is the process's peak resident set while streaming (VmHWM after resetting
it through /proc/self/clear_refs once the path is prepared: weights + runtime + activations);
``delta`` is that peak minus the resident set before the first frame (activations and
workspace). ``--threads 1`` pins torch and ONNX Runtime to one intra-op thread: on a shared
2-core box the default (one OpenMP thread per core) stalls whenever another process holds a
core. Prints a Markdown table; asserts nothing.

    python benchmarks/bench_nets.py [--nets small-cnn,ft-cnn] [--sizes 160x120,752x480]
        [--paths eager,ort] [--seconds 3] [--threads 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

NETS = ("small-cnn", "small-lstm", "ft-cnn", "ft-lstm")
SIZES = ("160x120", "256x160", "752x480")
PATHS = ("eager", "eager-cl", "fused-cl", "fused-cl-bf16", "ts-frozen", "ort")
TARGET_MS = 30.0  # the budget for small-cnn at 752x480 on this 2-core CPU
# Gomez-Ojeda et al. 2018, Table III (GTX Titan GPU): (ms, MiB); the paper's sizes are
# 256x180 and 756x480, matched here to 256x160 and 752x480
PAPER = {("ft-cnn", "256x160"): (23.80, 371), ("ft-cnn", "752x480"): (149.72, 1175),
         ("ft-lstm", "752x480"): (275.24, 3897), ("small-cnn", "160x120"): (4.77, 135),
         ("small-cnn", "752x480"): (48.4, 373)}


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _prepare(name: str, path: str, height: int, width: int, threads: int):
    """A callable running one frame (carrying state) for ``path`` on ``threads`` threads."""
    import numpy as np
    import torch

    from hdrvo_cli.export import export_onnx, exportable, initial_state
    from hdrvo_cli.nets import build_network
    from hdrvo_cli.nets.fuse import inference_copy

    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(0)
    net = build_network(name).eval()
    channels = 3 if net.input_mode == "rgb" else 1
    x = torch.rand(1, channels, height, width)
    state = initial_state(net, 1, height, width) if net.recurrent else None
    if path.startswith(("eager", "fused")):
        if path.startswith("fused"):
            net = inference_copy(net)
        if path != "eager":
            net = net.to(memory_format=torch.channels_last)
            x = x.contiguous(memory_format=torch.channels_last)
        amp = path.endswith("bf16")
        carried = {"state": None}

        def run() -> None:
            with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=amp):
                carried["state"] = net(x, carried["state"])[1]
        return run
    wrapper = exportable(inference_copy(net))
    inputs = (x,) if state is None else (x, state)
    if path == "ts-frozen":
        wrapper = wrapper.to(memory_format=torch.channels_last)
        inputs = (x.contiguous(memory_format=torch.channels_last), *inputs[1:])
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            graph = torch.jit.freeze(torch.jit.trace(wrapper, inputs, check_trace=False))
        carried = {"inputs": inputs}

        def run() -> None:
            with torch.inference_mode():
                out = graph(*carried["inputs"])
            if state is not None:
                carried["inputs"] = (carried["inputs"][0], out[1])
        return run
    import onnxruntime as ort

    with tempfile.TemporaryDirectory() as tmp:
        export_onnx(net, Path(tmp) / "net.onnx", {})
        model_bytes = (Path(tmp) / "net.onnx").read_bytes()
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.intra_op_num_threads = threads
    session = ort.InferenceSession(model_bytes, options,
                                   providers=["CPUExecutionProvider"])
    feeds = {"image": x.numpy()}
    if state is not None:
        feeds["state"] = state.numpy()

    def run() -> None:
        out = session.run(None, feeds)
        if state is not None:
            feeds["state"] = np.asarray(out[1])
    return run


def worker(name: str, size: str, path: str, seconds: float, threads: int) -> dict:
    """Measure one configuration in this process."""
    width, height = (int(v) for v in size.split("x"))
    run = _prepare(name, path, height, width, threads)
    run()  # warm-up: first-call allocations, oneDNN primitive creation
    exact = _reset_peak()
    before = _status_kib("VmRSS")
    times = []
    start = time.perf_counter()
    while len(times) < 3 or (time.perf_counter() - start < seconds and len(times) < 200):
        t = time.perf_counter()
        run()
        times.append((time.perf_counter() - t) * 1000)
    peak = _status_kib("VmHWM")  # without the reset: the peak since the process started
    return {"net": name, "size": size, "path": path, "threads": threads,
            "ms": statistics.median(times), "best_ms": min(times),
            "frames": len(times), "peak_mib": peak / 1024, "delta_mib": (peak - before) / 1024,
            "peak_exact": exact}


def _machine() -> str:
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f
                         if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import torch

    return (f"{model}, {os.cpu_count()} cores, torch {torch.__version__} "
            f"({torch.get_num_threads()} threads), Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f} at start")


def _table(rows: list[dict]) -> str:
    lines = ["| network | size | path | ms/frame median | best | peak MiB | delta MiB | "
             "paper ms (GPU) | paper MiB |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        paper = PAPER.get((r["net"], r["size"]))
        ms = f"{r['ms']:.1f} | {r['best_ms']:.1f}" if "ms" in r else f"failed: {r['error']} | -"
        mem = (f"{r['peak_mib']:.0f} | {r['delta_mib']:.0f}" if "ms" in r else "- | -")
        lines.append(f"| {r['net']} | {r['size']} | {r['path']} | {ms} | {mem} | "
                     f"{paper[0] if paper else ''} | {paper[1] if paper else ''} |")
    return "\n".join(lines)


def _target_lines(rows: list[dict]) -> str:
    """Fastest path per network at 752x480 against the 30 ms small-cnn target."""
    lines = []
    for name in NETS:
        done = [r for r in rows if r["net"] == name and r["size"] == "752x480" and "ms" in r]
        if done:
            best = min(done, key=lambda r: r["ms"])
            lines.append(f"- {name} at 752x480: fastest {best['path']} {best['ms']:.1f} ms "
                         f"(median) = {best['ms'] / TARGET_MS:.2f} x the {TARGET_MS:.0f} ms "
                         "target")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nets", default=",".join(NETS))
    parser.add_argument("--sizes", default=",".join(SIZES))
    parser.add_argument("--paths", default=",".join(PATHS))
    parser.add_argument("--seconds", type=float, default=3.0,
                        help="time budget per configuration after 3 frames (default 3); "
                        "the median and the best frame are reported")
    parser.add_argument("--threads", type=int, default=0,
                        help="intra-op threads for torch and ONNX Runtime (default 0: their "
                        "defaults, one per core); 1 is far faster when other processes "
                        "compete for the cores")
    parser.add_argument("--json", help="also write the rows as JSON to this file")
    parser.add_argument("--worker", nargs=3, metavar=("NET", "SIZE", "PATH"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker, args.seconds, args.threads)))
        return
    print(f"machine: {_machine()}; threads: {args.threads or 'default'}", file=sys.stderr)
    rows = []
    for name in args.nets.split(","):
        for size in args.sizes.split(","):
            for path in args.paths.split(","):
                cmd = [sys.executable, __file__, "--worker", name, size, path,
                       "--seconds", str(args.seconds), "--threads", str(args.threads)]
                done = subprocess.run(cmd, capture_output=True, text=True)
                if done.returncode == 0:
                    row = json.loads(done.stdout.strip().splitlines()[-1])
                else:
                    tail = (done.stderr.strip().splitlines() or ["?"])[-1]
                    row = {"net": name, "size": size, "path": path, "error": tail[:80]}
                rows.append(row)
                print(f"{name} {size} {path}: "
                      f"{row.get('ms', float('nan')):.1f} ms", file=sys.stderr, flush=True)
    print(_table(rows))
    print()
    print(_target_lines(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": _machine(), "threads": args.threads, "rows": rows}, f,
                      indent=1)


if __name__ == "__main__":
    main()
