"""A digest of every training item of a training config's data, in index order: two commits
that print the same digest give the same batches for the same seed (the samplers see the
same dataset length and the loaders the same items).

    python tools/digest_training_items.py --config conf/train/target.yaml \\
        --data.init_args.train_graphs D/graphs/KEY --data.init_args.val_graphs V/graphs/KEY

Any `--data.*` argument of `nrns train fit` may follow; ``--limit N`` digests the first N items.
"""

from __future__ import annotations

import argparse
import hashlib
import json

import numpy as np
import torch
import yaml


def tensors(item) -> list[torch.Tensor]:
    """The item's tensors in a fixed order, whatever kind of item it is."""
    if isinstance(item, torch.Tensor):
        return [item]
    if isinstance(item, (tuple, list)):
        return [t for part in item for t in tensors(part)]
    if isinstance(item, dict):
        return [t for key in sorted(item) for t in tensors(item[key])]
    return [t for key in sorted(item.keys()) for t in tensors(item[key])]  # a PyG Data


def data_module(config: str, overrides: list[str]):
    """The config's data module, with ``--data.*`` overrides, made as `nrns train fit` makes it."""
    import lightning as L
    from jsonargparse import ArgumentParser

    with open(config) as handle:
        data = yaml.safe_load(handle)["data"]
    parser = ArgumentParser()
    parser.add_subclass_arguments(L.LightningDataModule, "data")
    return parser.instantiate_classes(parser.parse_args(["--data", json.dumps(data), *overrides])).data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True)
    parser.add_argument("--limit", type=int, default=None)
    args, rest = parser.parse_known_args()
    module = data_module(args.config, rest)
    module.setup("fit")
    dataset = module.datasets["train"]
    count = len(dataset) if args.limit is None else min(args.limit, len(dataset))
    digest = hashlib.sha256()
    for index in range(count):
        for tensor in tensors(dataset[index]):
            digest.update(str(tensor.dtype).encode() + str(tuple(tensor.shape)).encode())
            digest.update(np.ascontiguousarray(tensor.numpy()).tobytes())
    name, total = type(module).__name__, len(dataset)
    print(f"{name}: {total} training items, digest of the first {count}: {digest.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
