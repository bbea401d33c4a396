"""The study: persistent storage, a trial budget shared by restarts and workers, and the worker loop.

Budget. `n_trials` counts every trial that ran or runs: complete, pruned, failed by an error, running or
waiting; not a trial whose drawn config was refused before any work (a bad definition spends no budget). A trial whose worker died (its heartbeat stopped for `grace_s`) is failed by Optuna and re-queued
with the same parameters (`RetryHeartbeatStaleTrialCallback`); the failed copy no longer counts, its retry does.
So a restarted search continues the count, and a killed trial is neither lost nor counted twice. (A worker
killed in the instant between creating a trial and its first heartbeat leaves a trial Optuna cannot tell
from a live one; `search.py <name> --fail-running` fails and re-queues such trials while no worker runs.)

Workers. Each worker counts and creates its next trial under a file lock beside the run store
(`<tracking.root>/sweeps/<name>.lock`), so workers never overshoot the budget: on one machine, and across
machines when the run store is on shared storage whose locks reach every node (flock over NFS on Linux).
"""

from __future__ import annotations

import contextlib
import secrets
import sys
import time
import warnings
from pathlib import Path

import optuna
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback, fail_stale_trials
from optuna.trial import TrialState
from sqlalchemy import text

from flowr2a.config_renames import renamed_override
from flowr2a.file_io import exclusive, sqlite_file
from flowr2a.search.definition import SearchDefinition

# Heartbeats and trial retries are marked experimental in Optuna; they are the documented way to recover
# the trials of killed workers, which a resumable search needs.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
DEFINITION_ERROR = "definition_error"  # user attribute of a trial whose drawn config was refused before work


def default_storage(definition: SearchDefinition, root: Path) -> str:
    return definition.storage or f"sqlite:///{(root / 'sweeps' / f'{definition.name}.db').resolve()}"


def open_storage(url: str, definition: SearchDefinition) -> RDBStorage:
    """The study's RDB storage with heartbeats, or a clear error naming the URL."""
    if (database := sqlite_file(url)) is not None:
        try:
            database.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise ValueError(f"storage {url!r} cannot be opened: {error}") from error
    try:
        return RDBStorage(
            url,
            heartbeat_interval=definition.heartbeat_s,
            grace_period=definition.grace_s,
            heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=3),
            engine_kwargs={"connect_args": {"timeout": 60}} if url.startswith("sqlite") else None,
        )
    except Exception as error:  # SQLAlchemy's errors differ by backend; all mean the same to the user
        raise ValueError(f"storage {url!r} cannot be opened: {type(error).__name__}: {error}") from error


def new_stream() -> int:
    """A process-unique sampler stream: two commands on one study (several machines, or two terminals) must
    not replay each other's draws, whatever their trial counts and worker indices."""
    return secrets.randbelow(2**31)


def make_sampler(definition: SearchDefinition, stream: int = 0) -> optuna.samplers.BaseSampler:
    """The search's sampler, seeded from the study's seed and `stream` (each trial keeps its stream as the
    user attribute `sampler_stream`: `search.py --sampler-stream` replays a process's draws)."""
    seed = definition.seed * 1_000_003 + stream
    if definition.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if definition.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True)


def make_pruner(definition: SearchDefinition) -> optuna.pruners.BasePruner:
    kind = definition.pruning.kind
    if kind == "median":
        return optuna.pruners.MedianPruner(
            n_startup_trials=3, n_warmup_steps=definition.pruning.warmup_epochs
        )
    if kind == "hyperband":
        return optuna.pruners.HyperbandPruner()
    return optuna.pruners.NopPruner()


def rename_old_params(storage: RDBStorage, study_name: str) -> dict[str, str]:
    """Spell a stored study's parameters with the config's new key names (`sampler.alpha` ->
    `pair_draws.alpha`: flowr2a.config_renames), so that a study begun before a rename goes on as the same
    study: its sampler learns from the earlier trials and their retries replay their values (their runs keep
    their fingerprints). Optuna has no rename, so this updates its `trial_params` table. Returns
    {old: new}."""
    try:
        study_id = storage.get_study_id_from_name(study_name)
    except KeyError:  # a new study: nothing stored yet
        return {}
    in_study = "trial_id IN (SELECT trial_id FROM trials WHERE study_id = :study)"
    with storage.engine.begin() as connection:
        names = connection.execute(
            text(f"SELECT DISTINCT param_name FROM trial_params WHERE {in_study}"), {"study": study_id}
        ).scalars()
        renamed = {name: new[1] for name in names if (new := renamed_override(name)) is not None}
        for old, new in renamed.items():
            connection.execute(
                text(f"UPDATE trial_params SET param_name = :new WHERE param_name = :old AND {in_study}"),
                {"new": new, "old": old, "study": study_id},
            )
    return renamed


def load_study(definition: SearchDefinition, storage: RDBStorage, stream: int = 0) -> optuna.Study:
    """The study (created on first use), its sampler seeded with `stream` (`new_stream` per process); the
    parameters of a study begun before a config key was renamed are renamed first (`rename_old_params`)."""
    renamed = rename_old_params(storage, definition.name)
    if renamed:
        print(f"study {definition.name}: its trials' parameters renamed {renamed}", file=sys.stderr)
    directions = [o.direction for o in definition.objectives]
    study = optuna.create_study(
        storage=storage, study_name=definition.name, directions=directions, load_if_exists=True,
        pruner=make_pruner(definition),
    )  # fmt: skip
    if study.directions != [optuna.study.StudyDirection[d.upper()] for d in directions]:
        raise ValueError(
            f"study {definition.name!r} in this storage has other directions: {study.directions}"
        )
    study.sampler = make_sampler(definition, stream)
    names = [o.metric for o in definition.objectives]
    if study.metric_names != names:  # optuna-dashboard labels the objectives with these, not "Objective 0"
        study.set_metric_names(names)  # experimental in Optuna: its warning is off module-wide (above)
    return study


def budget_used(study: optuna.Study) -> int:
    """Trials that count toward the budget (see the module docstring): not a dead worker's trial that was
    retried, nor one whose parameters the configuration refused before any work (`DEFINITION_ERROR`)."""
    trials = study.get_trials(deepcopy=False)
    # A retry's history lists every trial it replaces (the original and earlier retries that died too).
    retried = {n for t in trials for n in RetryHeartbeatStaleTrialCallback.retry_history(t)}
    refused = {t.number for t in trials if t.state == TrialState.FAIL and DEFINITION_ERROR in t.user_attrs}
    return sum(
        1
        for t in trials
        if (t.state != TrialState.FAIL or t.number not in retried) and t.number not in refused
    )


def fail_running(study: optuna.Study, storage: RDBStorage) -> list[int]:
    """Fail every RUNNING trial and re-queue its parameters (for a trial whose worker died before its first
    heartbeat, which Optuna cannot see as stale); only while no worker runs. Returns the trial numbers."""
    retry = RetryHeartbeatStaleTrialCallback(max_retry=3)
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        retry(study, trial)
        failed.append(trial.number)
    return failed


def run_worker(study: optuna.Study, objective, budget: int, lock_path: Path, poll_s: float) -> int:
    """Run trials until the budget is used and no trial is left running; returns how many ran here."""
    ran = 0
    while True:
        lock = contextlib.ExitStack()
        lock.enter_context(exclusive(lock_path))
        try:
            fail_stale_trials(study)  # dead workers' trials: failed and re-queued (same parameters)
            waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
            if budget_used(study) >= budget and not waiting:  # a queued retry is inside the budget: run it
                if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                    return ran
                lock.close()
                time.sleep(poll_s)  # wait: a running trial may still die and need a retry
                continue

            def unlocking(trial, lock=lock):  # the trial exists (RUNNING) now: others may count it
                lock.close()
                return objective(trial)

            study.optimize(unlocking, n_trials=1, catch=(Exception,), gc_after_trial=True)
            ran += 1
        finally:
            lock.close()
