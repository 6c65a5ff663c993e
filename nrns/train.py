"""`nrns train {fit,validate,test,predict}`: the Lightning CLI over our models and data.

Configs live in ``conf/train/``. A run's folder is ``trainer.default_root_dir`` (under
``runs/``): CSV logs, the resolved ``config.yaml`` and ``run.json`` go to a new
``logs/version_N`` for each run, so two runs never collide; checkpoints go to
``checkpoints/`` of the run folder (``last.ckpt`` for ``--ckpt_path last``, the best by the
module's monitored metric), and ``checkpoints/network.pt`` holds the plain network (its
class, init arguments and state dict, loadable with ``torch.load(..., weights_only=True)``)
of the best epoch so far by that metric, with ``checkpoints/network.json`` saying which;
``curves.png`` plots the losses and validation metrics over the epochs.
``training.json`` remembers the model, data and seed a run folder was trained
with: a fit (or a resume with ``--ckpt_path last``) with other ones is refused.
"""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.utilities import rank_zero_only

from nrns.models.checkpoints import save_network
from nrns.runinfo import atomic_write_text
from nrns.tracking import TrackingConfig

DEFAULT_ROOT = Path("runs/train")
TRAINER_RESULT_KEYS = ("precision", "accumulate_grad_batches", "gradient_clip_val", "gradient_clip_algorithm")


class RunInfo(L.Callback):
    """Writes package versions and the git commit beside the run's config.yaml."""

    def setup(self, trainer, pl_module, stage):
        from nrns.runinfo import run_info

        folder = Path(trainer.log_dir or trainer.default_root_dir)  # a collective: every rank asks
        if not trainer.is_global_zero:
            return
        info = run_info(stage=stage, devices=trainer.num_devices, strategy=type(trainer.strategy).__name__)
        atomic_write_text(folder / "run.json", json.dumps(info, indent=2) + "\n")


class ExportNetwork(L.Callback):
    """Saves ``pl_module.network`` to ``folder/network.pt`` (`save_network`) after each
    epoch whose ``monitor`` (validated this epoch) is the best so far by ``mode``, or after
    every epoch where there is no such metric; ``network.json`` names the epoch and its
    value. The best value so far is kept in the training checkpoint, so a resumed run
    exports only a better one."""

    def __init__(self, folder: Path, monitor: str | None, mode: str = "max"):
        self.folder = Path(folder)
        self.monitor, self.mode = monitor, mode
        self.best: float | None = None

    def on_train_epoch_end(self, trainer, pl_module):
        value = trainer.callback_metrics.get(self.monitor) if self.monitor else None
        value = None if value is None else float(value)
        if value is not None and math.isnan(value):
            return
        if self.best is not None:  # an epoch without its validation never replaces the best
            if value is None or ((value <= self.best) if self.mode == "max" else (value >= self.best)):
                return
        if value is not None:
            self.best = value
        self._export(trainer.current_epoch, value, pl_module.network)

    @rank_zero_only
    def _export(self, epoch: int, value: float | None, network) -> None:
        save_network(network, self.folder / "network.pt")
        exported = {"epoch": epoch, "monitor": self.monitor, "value": value}
        atomic_write_text(self.folder / "network.json", json.dumps(exported, indent=2) + "\n")

    def state_dict(self):
        return {"best": self.best}

    def load_state_dict(self, state_dict):
        self.best = state_dict.get("best")


class Curves(L.Callback):
    """Draws ``folder/curves.png`` (`nrns.plots.plot_curves`) at the end of a fit, from the
    CSV logs of every run of the folder (``logs/version_N``, a resume's too)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    @rank_zero_only
    def on_fit_end(self, trainer, pl_module):
        import csv

        from nrns.plots import plot_curves

        for logger in trainer.loggers:
            if isinstance(logger, CSVLogger):
                logger.save()
        versions = sorted((self.folder / "logs").glob("version_*/metrics.csv"), key=lambda p: int(p.parent.name[8:]))
        rows = [row for path in versions for row in csv.DictReader(path.open())]
        if rows:
            plot_curves(self.folder / "curves.png", rows)


class TrackedFiles(L.Callback):
    """Attaches the run's config, curves and exported epoch to its MLflow run at the end."""

    def __init__(self, folder: Path, run, logs: CSVLogger):
        # The CSV logger's folder, not trainer.log_dir: that is a collective, and fast_dev_run
        # swaps the trainer's loggers for a dummy.
        self.folder, self.run, self.logs = Path(folder), run, logs

    @rank_zero_only
    def on_fit_end(self, trainer, pl_module):
        self.run.log_artifact(Path(self.logs.log_dir) / "config.yaml")
        self.run.log_artifact(self.folder / "curves.png")
        self.run.log_artifact(self.folder / "checkpoints" / "network.json")


def _run_logger(run):
    """Lightning's `MLFlowLogger` into ``run``, its hyperparameters logged as the run's
    params are (a resume with other loader settings keeps the first values)."""
    from lightning.fabric.utilities.logger import _convert_params, _flatten_dict
    from lightning.pytorch.loggers import MLFlowLogger

    class RunLogger(MLFlowLogger):
        @rank_zero_only
        def log_hyperparams(self, params) -> None:
            run.log_params({key: str(value)[:250] for key, value in _flatten_dict(_convert_params(params)).items()})

    return RunLogger(tracking_uri=run.uri, run_id=run.run_id)


class NRNSCLI(LightningCLI):
    """LightningCLI whose logger, checkpoints and exports follow the run folder; a fit is
    an MLflow run too (`nrns.tracking`, ``--tracking.*``), its curves through Lightning's
    `MLFlowLogger` beside the CSV logs."""

    def __init__(self, argv: list[str], **kwargs):
        self.argv = list(argv)  # as given, for the MLflow run's command line
        super().__init__(args=argv, **kwargs)

    def add_arguments_to_parser(self, parser) -> None:
        parser.add_class_arguments(TrackingConfig, "tracking")

    def _tracking_run(self, root: Path):
        """The fit's MLflow run (a resume's: the folder's), or None; opened by the first
        process only (the others of a multi-process fit log nothing)."""
        if self.subcommand != "fit" or rank_zero_only.rank != 0:
            return None
        from nrns.config import plain
        from nrns.tracking import flatten, open_run

        config = plain(self.config[self.subcommand].as_dict())
        config.pop("tracking", None)
        data = flatten(config.get("data", {}))
        inputs = {
            key.split(".")[-1]: value
            for key, value in data.items()
            if key.endswith(("_graphs", "_dataset", "checkpoint")) and value not in ("None", "")
        }
        command = shlex.join(["nrns", "train", *self.argv])
        return open_run(
            self._get(self.config_init, "tracking"), root, f"train {root.name}", command, flatten(config), inputs
        )

    def instantiate_trainer(self, **kwargs):
        trainer_config = self._get(self.config_init, "trainer", default={})
        root = Path(trainer_config.get("default_root_dir") or DEFAULT_ROOT)
        extra = []
        if trainer_config.get("logger") in (None, True):
            run = self._tracking_run(root)
            kwargs["logger"] = [CSVLogger(save_dir=root, name="logs")]
            if run is not None:
                kwargs["logger"].append(_run_logger(run))
                extra.append(TrackedFiles(root, run, kwargs["logger"][0]))
        monitor, mode = getattr(self.model, "monitor", (None, "min"))
        self.trainer_defaults["callbacks"] = [
            ModelCheckpoint(
                dirpath=root / "checkpoints",
                filename="epoch{epoch:03d}",
                auto_insert_metric_name=False,
                monitor=monitor,
                mode=mode,
                save_last=True,
                save_top_k=1,
            ),
            ExportNetwork(root / "checkpoints", monitor, mode),
            RunInfo(),
            Curves(root),
            *extra,
        ]
        return super().instantiate_trainer(**kwargs)

    def before_fit(self) -> None:
        """Refuse to train into a run folder trained with other settings that change the
        weights: the model, the data (not its loader workers), the seed and the trainer's
        numerics; the epochs, devices and logging may change (a resume trains on)."""
        from nrns.config import plain
        from nrns.runinfo import check_or_write_settings

        config = self.config[self.subcommand].as_dict()
        data = plain(config["data"])
        data.get("init_args", {}).pop("num_workers", None)
        if data.get("init_args", {}).get("metric_map", "") is None:  # BC's option since: folders before it resume
            del data["init_args"]["metric_map"]
        settings = {
            "model": plain(config["model"]),
            "data": data,
            "seed_everything": config["seed_everything"],
            "trainer": {key: plain(config["trainer"].get(key)) for key in TRAINER_RESULT_KEYS},
        }
        check_or_write_settings(Path(self.trainer.default_root_dir) / "training.json", settings, "a training run")


def main(argv: list[str]) -> int:
    import warnings

    # The `nrns train` arguments arrive as `args`; sys.argv keeps the full command line so
    # that DDP can relaunch it. Lightning warns about having both; that is intended here.
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended to run from within Python")
    NRNSCLI(
        argv,
        subclass_mode_model=True,
        subclass_mode_data=True,
        parser_kwargs={"parser_mode": "omegaconf", "prog": "nrns train"},
        save_config_kwargs={"overwrite": False},
        trainer_defaults={"default_root_dir": str(DEFAULT_ROOT)},
    )
    return 0
