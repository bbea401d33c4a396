"""Many inference-only points of one trained model, tracked, in one process and one pass over the split.

Each point (a composed config that differs from the others in inference knobs only: CFG scale, N, K, the
t_init and r_high ranges, the selector's weights, a baseline's inference weights, the evaluation) is its
own run: its own record and run fingerprint, skipped when a finished run has that fingerprint, recorded as
reusing the checkpoint of the run that trained the model. The checkpoint is loaded once, every test batch
is perceived once for all points, and every scene is simulated in one scorer call (`evaluate_points`).

    python -m flowr2a.app.point_runs <points.json>   # [{"overrides": [...], "run_dir": "..."}, ...]
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from flowr2a.app.build import build_data, load_trained
from flowr2a.app.tracked_run import remove_unrecorded
from flowr2a.config_utils import plain
from flowr2a.evaluation.evaluate import EvaluationPoint, evaluate_points
from flowr2a.tracking.knobs import fingerprints_of
from flowr2a.tracking.run_record import RunRecord
from flowr2a.tracking.run_store import RunStore
from flowr2a.training.datamodule import DenseRewardDataModule
from flowr2a.training.planners import check_overrides, planner_kind

CONF = Path(__file__).resolve().parents[3] / "conf"


@dataclass
class PointRun:
    cfg: DictConfig
    overrides: list[str]
    run_dir: Path

    @property
    def fingerprints(self) -> dict[str, str]:
        return fingerprints_of(self.cfg)


def compose_point(overrides: list[str], run_dir: Path) -> PointRun:
    """The config `python train.py <overrides>` would run, composed in-process."""
    with initialize_config_dir(str(CONF), version_base=None):
        return PointRun(compose("config", overrides=overrides), list(overrides), Path(run_dir))


def run_points(points: list[PointRun]) -> list[dict]:
    """Evaluate every point not finished yet; returns the records (finished earlier or now). Bad input (a
    bad knob, points of different models, a model not trained yet) fails before any record is made."""
    if not points:
        return []
    configs = []
    for point in points:  # every knob checked before any record or evaluation
        check_overrides(planner_kind(point.cfg), point.overrides)
        configs.append(build_data(point.cfg))
    fingerprints = [point.fingerprints for point in points]
    models = {fp["training_fingerprint"] for fp in fingerprints}
    if len(models) > 1:
        raise ValueError(f"points of {len(models)} different trained models; one model per call")
    first = points[0].cfg
    store = RunStore(Path(first.tracking.root).resolve())
    source = store.trained_checkpoint(models.pop())
    if source is None:
        raise ValueError(
            f"no finished training of this model in {first.tracking.root}; train it first "
            f"(python train.py {' '.join(points[0].overrides)})"
        )
    done = [store.done_run(fp["run_fingerprint"]) if p.cfg.tracking.skip_done else None
            for p, fp in zip(points, fingerprints)]  # fmt: skip
    pending = [i for i, record in enumerate(done) if record is None]
    for i, record in enumerate(done):
        if record is not None:
            remove_unrecorded(points[i].run_dir)
    if pending:
        records = _evaluate(points, configs, fingerprints, pending, *source)
        for i, record in zip(pending, records):
            done[i] = record
    return done


def _evaluate(points, configs, fingerprints, pending, source: dict, checkpoint: Path) -> list[dict]:
    """Load the checkpoint once, make the pending points' records, evaluate them split by split."""
    first = points[pending[0]].cfg
    if first.threads:
        torch.set_num_threads(int(first.threads))
    L.seed_everything(int(first.seed), workers=True)
    job, data, _, _ = configs[pending[0]]
    stores = labeled_test_sizes([configs[i][1] for i in pending])
    module = load_trained(checkpoint, first)
    reused = {"status": "reused", "from_run": source["run_id"], "checkpoint": str(checkpoint), "done": True}
    records = [
        RunRecord.create(points[i].run_dir, points[i].cfg, points[i].overrides, fingerprints[i])
        for i in pending
    ]
    try:
        for record in records:
            record.update(training={**reused, "seconds": 0.0})
            record.start_heartbeat()
        groups: dict[tuple, list[int]] = {}
        for slot, i in enumerate(pending):  # one pass per split read: per test split size, batch size
            groups.setdefault(configs[i][3].one_pass, []).append(slot)
        for (split, _, _), slots in groups.items():
            evaluated = [
                EvaluationPoint(
                    configs[pending[s]][2], configs[pending[s]][3], plain(points[pending[s]].cfg, "model")
                )
                for s in slots
            ]
            dataset = stores[configs[pending[slots[0]]][1].job.test_logs].datasets[split]
            evaluate_points(
                module.model, dataset, evaluated, job.sim, int(first.seed), data.scene_pool,
                module.apply_inference_knobs,
            )  # fmt: skip
            for s, point in zip(slots, evaluated):
                records[s].update(evaluation_seconds=point.seconds)
                records[s].finish(point.metrics, point.scene_metrics)
    except BaseException as error:
        for record in records:
            if record.data["status"] == "running":
                record.fail(error)
        raise
    finally:
        for store in stores.values():
            store.scene_pool.close()
    return [record.data for record in records]


def labeled_test_sizes(modules: list[DenseRewardDataModule]) -> dict[int, DenseRewardDataModule]:
    """One data module per test split size among the points' (test logs -> the first point's module of
    it), labeled and open. The points share their training, so all else of their data is the same."""
    stores = {}
    for data in modules:
        if data.job.test_logs not in stores:
            data.prepare_data()
            data.setup("test")
            stores[data.job.test_logs] = data
    return stores


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: python -m flowr2a.app.point_runs <points.json>")
    specs = json.loads(Path(argv[0]).read_text())
    records = run_points([compose_point(s["overrides"], Path(s["run_dir"])) for s in specs])
    print(f"{len(records)} point(s): " + ", ".join(f"{r['run_id']} {r['status']}" for r in records))


if __name__ == "__main__":
    main(sys.argv[1:])
