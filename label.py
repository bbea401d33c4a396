"""Label the dense action-reward dataset: every vocabulary entry and the human trajectory, simulated and
scored in every scene, with the model inputs and targets, into a versioned, resumable, sharded store.

    python label.py                          # every split, all logs, on every core given
    python label.py split=train shard=2/8    # one shard (any job array can run the n shards)
    python label.py -m shard=0/4,1/4,2/4,3/4 num_workers=1 hydra/launcher=joblib
    python label.py split=none               # only the stores' vocabulary and manifest (before a job array)
    python label.py split=test evaluation.test_scenes=2000   # the test split of that size: a store of its own

Train and val go to the training store, the test split to a store of its own per test size
(`flowr2a.data.store_keys`). A killed run resumes at the first unlabeled log when the same command is run
again.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from flowr2a.config_renames import exit_if_renamed
from flowr2a.data.config import SPLITS, ShardSpec
from flowr2a.data.pipeline import LabelPool, available_cores, job_from_config, label_shard, prepare_store


def parse_request(cfg: DictConfig) -> tuple[list[str], ShardSpec, int]:
    splits = {"all": list(SPLITS), "none": []}.get(cfg.split, [cfg.split])
    if any(s not in SPLITS for s in splits):
        raise ValueError(f"split={cfg.split!r}; allowed: {[*SPLITS, 'all', 'none']}")
    workers = available_cores() if cfg.num_workers is None else int(cfg.num_workers)
    if workers < 1:
        raise ValueError(f"num_workers={cfg.num_workers} must be >= 1 (or null for every core given)")
    return splits, ShardSpec.parse(cfg.shard, cfg.num_shards), workers


@hydra.main(version_base=None, config_path="conf", config_name="label")
def main(cfg: DictConfig) -> None:
    job, vocab = job_from_config(cfg)
    splits, shard, workers = parse_request(cfg)
    for split in splits:  # check every split's shard range before the first one starts
        shard.logs(job.num_logs(split))
    paths = {}
    with LabelPool(workers) as pool:  # one set of worker processes for every split
        for split in splits:  # each builds its store's vocabulary and manifest first
            paths[split] = label_shard(job, vocab, split, shard, pool=pool)
    if not splits:  # split=none: the vocabulary and manifest of the training store and the test store
        paths = {split: prepare_store(job, vocab, split)[0] for split in ("train", "test")}
    for path in dict.fromkeys(paths.values()):
        print(f"store: {path}")


if __name__ == "__main__":
    exit_if_renamed()  # before Hydra parses the command line
    main()
