"""Does G_D learn? Generates passive videos in training scenes and in held-out (val)
scenes, builds their graphs, and prints G_D's frontier-ranking accuracy on the held-out
scenes before and after a short training, beside chance (a random pick among the frontier).

    python tools/check_distance_learning.py [--train-scenes 16] [--val-scenes 4] [--epochs 8]
        [--out runs/check_distance]

Datasets and graphs are kept in --out, so a rerun reuses them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import lightning as L

from nrns.data.datamodules import DistanceData
from nrns.data.graphs import GraphConfig, build_graphs
from nrns.data.videos import VideoGenerationConfig, generate_videos
from nrns.models.distance import DistanceModule
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-scenes", type=int, default=16)
    parser.add_argument("--val-scenes", type=int, default=4)
    parser.add_argument("--videos-per-scene", type=int, default=8)
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--samples-per-scene", type=int, default=1000)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--out", type=Path, default=Path("runs/check_distance"))
    args = parser.parse_args()

    encoder = EncoderConfig()
    folders = {}
    for split, scenes in (("train", args.train_scenes), ("val", args.val_scenes)):
        videos = VideoGenerationConfig(
            split=split, scenes=scenes, videos_per_scene=args.videos_per_scene, points=(3, 4)
        )
        root = args.out / f"videos_{split}"
        generate_videos(WorldConfig(), videos, root)
        folders[split] = build_graphs(root, encoder, GraphConfig())

    L.seed_everything(0)
    data = DistanceData(
        train_graphs=folders["train"],
        val_graphs=folders["val"],
        samples_per_scene=args.samples_per_scene,
        batch_size=32,
    )
    module = DistanceModule(lr=args.lr)
    trainer = L.Trainer(
        max_epochs=args.epochs,
        accelerator="cpu",
        default_root_dir=args.out / "train",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
    )
    before = trainer.validate(module, datamodule=data, verbose=False)[0]
    trainer.fit(module, datamodule=data)
    after = trainer.validate(module, datamodule=data, verbose=False)[0]
    samples = {split: len(data.datasets[split]) for split in ("train", "val")}
    print(
        f"G_D on held-out scenes ({samples['val']} samples from {args.val_scenes} val scenes; trained on "
        f"{samples['train']} from {args.train_scenes} train scenes, {args.epochs} epochs, lr {args.lr:g})"
    )
    print(f"  chance (random frontier node):  {after['val/rank_chance']:.3f}")
    print(
        f"  before training:  rank acc {before['val/rank_acc']:.3f}, distance error "
        f"{before['val/distance_error_m']:.2f} m, MSE {before['val/loss']:.4f}"
    )
    print(
        f"  after training:   rank acc {after['val/rank_acc']:.3f}, distance error "
        f"{after['val/distance_error_m']:.2f} m, MSE {after['val/loss']:.4f}"
    )


if __name__ == "__main__":
    main()
