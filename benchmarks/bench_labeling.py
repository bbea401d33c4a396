"""Labeling throughput of a fresh store on this machine, as a user runs it: `label.py` on an empty data root
with every core (its default worker count), V = 1024 unless --vocab-size; the vocabulary build
(`split=none`) timed apart from the labeling of the scenes (world generation, the reference plan,
scoring the vocabulary and the human, density, inputs and targets, the store's files). With --baseline,
the same in an earlier checkout, side by side. Peak memory: the largest resident set of any process.

Target (issue 13): >= 10 scenes/s on the 2 cores for the default store, world generation included.

    python benchmarks/bench_labeling.py [--logs 60 10 10] [--vocab-size 1024] [--baseline ../base]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from side_by_side import check_baseline, load_average, ratio, run_in


def measure(args: dict) -> dict:
    """Seconds of the vocabulary and of labeling the splits, scenes labeled, peak RSS (MiB)."""
    with tempfile.TemporaryDirectory() as root:
        train, val, test = args["logs"]
        frames = frames_per_log()
        common = [
            sys.executable, "label.py", f"data.root={root}", f"hydra.run.dir={root}/hydra",
            f"data.train.num_logs={train}", f"data.val.num_logs={val}", test_size_override(test, frames),
            f"vocab.size={args['vocab_size']}",
        ]  # fmt: skip
        seconds = {}
        for name, split in (("vocabulary", "none"), ("labeling", "all")):
            start = time.perf_counter()
            subprocess.run([*common, f"split={split}"], check=True, capture_output=True, text=True)
            seconds[name] = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        return {**seconds, "scenes": (train + val + test) * frames, "peak_mib": peak}


def test_size_override(logs: int, frames: int) -> str:
    """The test split's size as the tree this runs in spells it: `evaluation.test_scenes` (in scenes) since
    it left the data config, `data.test.num_logs` before."""
    if (Path.cwd() / "conf" / "evaluation" / "default.yaml").is_file():
        return f"evaluation.test_scenes={logs * frames}"
    return f"data.test.num_logs={logs}"


def frames_per_log() -> int:
    """Scenes per log in the tree this runs in (its conf/world), to count the scenes labeled."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(Path.cwd() / "conf"), version_base=None):
        return int(compose("label").world.log.frames_per_log)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--logs", type=int, nargs=3, default=[60, 10, 10], help="train / val / test logs")
    parser.add_argument("--vocab-size", type=int, default=1024)
    parser.add_argument("--baseline", default=None, help="a checkout of an earlier commit to compare with")
    parser.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    baseline = check_baseline(args.baseline)
    settings = {"logs": args.logs, "vocab_size": args.vocab_size}
    print(f"label.py on a fresh data root, {sum(args.logs)} logs, V = {args.vocab_size}; {load_average()}")
    here = Path(__file__).resolve().parents[1]
    rows = [("current", run_in(here, Path(__file__).resolve(), settings))]
    if baseline:
        rows.append(("baseline", run_in(baseline, Path(__file__).resolve(), settings)))
    print(f"{'tree':<9} {'vocabulary s':>12} {'labeling s':>10} {'scenes/s':>9} {'peak MiB':>9}")
    for name, r in rows:
        rate = r["scenes"] / r["labeling"]
        print(f"{name:<9} {r['vocabulary']:12.1f} {r['labeling']:10.1f} {rate:9.2f} {r['peak_mib']:9.0f}")
    if baseline:
        (_, new), (_, old) = rows
        print(
            f"labeling speed-up {ratio(old['labeling'], new['labeling'])}, "
            f"vocabulary {ratio(old['vocabulary'], new['vocabulary'])}"
        )
    print(load_average())


if __name__ == "__main__":
    main()
