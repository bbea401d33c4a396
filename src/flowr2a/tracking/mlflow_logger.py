"""`logger=mlflow`: a run's training curves logged live into the MLflow run that mirrors its record.

The MLflow run is the one `flowr2a.tracking.mlflow_mirror` keeps for the record (found or created by the
tag `flowr2a.run_id`), so the curves, the record's knobs and metrics and its artifacts end up in one MLflow
run. At the end of the tracked run (done, failed or pruned) the record is mirrored into it (`mirror_run`).
"""

from __future__ import annotations

from pathlib import Path

from lightning.pytorch.loggers import MLFlowLogger
from omegaconf import DictConfig

from flowr2a.tracking.mlflow_mirror import CURVES_TAG, Mirror, artifact_root, default_uri, open_client
from flowr2a.tracking.run_record import RECORD_NAME
from flowr2a.tracking.run_store import read_record


class RecordMLFlowLogger(MLFlowLogger):
    """Lightning's MLFlowLogger, less what the record does better: the params are the record's training and
    inference knobs (not the module's nested hyper-parameters, whose long values MLflow would truncate), and
    the run's status is the record's, set when the run ends (not FINISHED when fitting ends: the
    evaluation still follows, and may fail)."""

    def log_hyperparams(self, params, *args, **kwargs) -> None:
        pass

    def finalize(self, status: str = "success") -> None:
        pass


def store_uri(cfg: DictConfig) -> str:
    """The MLflow tracking URI of this config: `logger.tracking_uri`, else the run store's own."""
    return cfg.logger.get("tracking_uri") or default_uri(Path(cfg.tracking.root).resolve())


def mlflow_logger(cfg: DictConfig, run_dir: Path) -> RecordMLFlowLogger:
    """The logger of the run in `run_dir`, writing into its record's MLflow run."""
    uri = store_uri(cfg)
    client = open_client(uri)
    record = read_record(run_dir / RECORD_NAME)
    mlflow_id, _ = Mirror(client, artifact_root(uri)).run_for(record)
    client.set_tag(mlflow_id, CURVES_TAG, "lightning")
    return RecordMLFlowLogger(tracking_uri=uri, run_id=mlflow_id)


def mirror_run(cfg: DictConfig, run_dir: Path) -> None:
    """Mirror the ended run's record into MLflow. A failure here never changes the run's outcome: it is said,
    with the command that exports the run again."""
    uri = store_uri(cfg)
    try:
        Mirror(open_client(uri), artifact_root(uri)).export(read_record(run_dir / RECORD_NAME))
    except Exception as error:
        print(
            f"warning: the run {run_dir.name} could not be mirrored into MLflow ({type(error).__name__}: "
            f"{error}); `python runs.py mlflow --root {cfg.tracking.root} --uri {uri}` exports it again"
        )
