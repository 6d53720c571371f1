"""The training loop: epochs and their phases, the optimisers and their schedules, exact
resume from OUT/last.pt, logging; one method's forward/backward per micro-batch comes from
its actor (``BaselineActor`` or ``TDAActor``; with ``arch: tdanano``, TDA-Nano's
``NanoBaselineActor`` or ``NanoTDAActor``, whose module also says what trains in each epoch).

Each optimiser step: finite losses and gradients only: clip each network's gradient norm
over its optimised parameters, step both optimisers (a non-finite loss or norm skips the step).

Multi-process: run under ``torchrun``; the tracker is wrapped in
DistributedDataParallel, the discriminator's gradients are averaged by hand, loss
normalisers are summed over processes, so N processes make the step one process makes with
the global batch.
"""

from __future__ import annotations

import csv
import math
import os
import random
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
import torch.nn as nn
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from ..config import TrackerConfig, to_dict
from ..data.nano_labels import NanoGeometry
from ..devices import resolve_device
from ..errors import TdaError
from ..models.checkpoint import TRAIN_FORMAT, atomic_write, save_checkpoint
from ..models.network import TCTrackNet
from ..models.tdanano import save_tdanano
from .actors import BaselineActor, TDAActor
from .config import TrainConfig, check_arch, check_recipe
from .feature_cache import cache_features, cache_gib, cached_batches
from .loaders import epoch_samples, micro_batches, my_chunks, open_sets, to_device
from .nano_actors import (
    NanoBaselineActor,
    NanoTDAActor,
    nano_base_trains,
    nano_frozen,
    nano_model,
    nano_optimizer,
)
from .phases import (
    backbone_fixed,
    frozen_parts,
    make_optimizer,
    orphan_names,
    set_bn_modes,
)
from .pretrained import load_pretrained, read_pretrained
from .schedule import discriminator_lr, tracker_lr_factor


def _dist_info() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return rank, world, local


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    torch.manual_seed(seed)


class Trainer:
    """One training run of ``cfg``: the baseline (labelled source only) or TDA (source plus
    target, when ``da.enabled`` and there is target data), written to ``cfg.out``."""

    def __init__(self, cfg: TrainConfig, device: str | None = None, resume: bool = False, progress: bool = True,
                 sets: dict | None = None):
        """``sets`` ({"source": [...], "target": [...]}) replaces the readers built from
        ``cfg.data`` (tests pass small in-memory sets)."""
        self.cfg = cfg
        self.rank, self.world, local = _dist_info()
        if self.world > 1 and not dist.is_initialized():
            backend = "nccl" if torch.cuda.is_available() and device != "cpu" else "gloo"
            dist.init_process_group(backend)
        if device in (None, "", "auto"):
            device = f"cuda:{local}" if torch.cuda.is_available() else "cpu"
        elif device == "cuda" and self.world > 1:
            device = f"cuda:{local}"
        self.device = torch.device(resolve_device(device))
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        self.main = self.rank == 0
        self.progress = progress and self.main
        self.out = Path(cfg.out)
        seed_everything(cfg.seed)

        opt = cfg.optim
        if opt.batch_size % (self.world * opt.accumulate):
            raise TdaError(f"optim.batch_size {opt.batch_size} must divide by processes x accumulate "
                           f"({self.world} x {opt.accumulate})")
        self.micro = opt.batch_size // (self.world * opt.accumulate)
        check_arch(cfg)
        check_recipe(cfg)
        self.nano = cfg.arch == "tdanano"
        if cfg.recipe == "official" and self.world > 1 and cfg.da.enabled and cfg.da.legacy_grl:
            raise TdaError("the official recipe trains in one process: da.legacy_grl squares the discriminator's "
                           "sum over the whole batch, which does not split over processes")
        self.notes: list[str] = []  # logged when training starts
        self._orphans: set[str] = set()  # legacy_clip: parameters with a gradient, left out of the optimiser
        self._orphan_keep: dict[str, torch.Tensor] = {}

        if self.nano:
            self._init_nano(sets)
            if resume:
                self._resume()
            return
        pretrained = None
        if cfg.pretrained:  # read first: the switches that come with the weights shape the network
            state, src, notes = read_pretrained(cfg, cfg.pretrained)
            pretrained = (state, src)
            self.notes += notes
        self.model = TCTrackNet(cfg.model).to(self.device)
        known = [n for n, _ in self.model.backbone.named_children()]
        if unknown := [l for l in opt.train_layers if l not in known]:
            raise TdaError(f"optim.train_layers: unknown backbone layer(s) {', '.join(unknown)} "
                           f"(the layers are {', '.join(known)})")
        if pretrained is not None:
            load_pretrained(self.model, *pretrained)
        names = [n for n, _ in self.model.named_parameters()]
        if bad := [p for p in opt.train_only if not any(n.startswith(p) for n in names)]:
            tops = sorted({".".join(n.split(".")[:2]) for n in names})
            raise TdaError(f"optim.train_only: {', '.join(bad)} names no parameter "
                           f"(the modules are {', '.join(tops)})")
        if opt.feature_cache and not all(backbone_fixed(self.model, opt, e)
                                         for e in {0, min(opt.freeze_epochs, opt.epochs - 1)}):
            raise TdaError("optim.feature_cache needs the backbone fixed in every epoch: set optim.train_only "
                           "(no backbone. prefix), or optim.train_layers: [] ")
        self.geo = self.model.geometry
        if self.world > 1 and self.device.type == "cuda" and opt.sync_bn:
            self.model = nn.SyncBatchNorm.convert_sync_batchnorm(self.model)

        if sets is None and opt.epochs == 0:
            sets = {"source": [], "target": []}  # nothing is trained: no sample is ever drawn
        self.sets = sets if sets is not None else open_sets(cfg)
        self.da = cfg.da.enabled and bool(self.sets.get("target"))
        self.actor = (TDAActor if self.da else BaselineActor)(cfg, self.geo, self.device)
        self.discs = self.actor.discs
        self.d_opt = None
        if self.da:
            self.d_opt = torch.optim.Adam(self.discs.parameters(), lr=cfg.da.d_lr, betas=tuple(cfg.da.d_betas))
        self.start_epoch = 0
        self.cache: dict[str, dict[str, torch.Tensor]] = {}
        self.opt = None
        self._resume_opt_state = None
        if resume:
            self._resume()

    def _init_nano(self, sets: dict | None) -> None:
        """``arch: tdanano``: the network from ``cfg.pretrained``, NanoTrack's geometry and
        targets, the TDA-Nano actor."""
        cfg = self.cfg
        self.model, self.nano_track_config, notes = nano_model(cfg)
        self.model = self.model.to(self.device)
        self.notes += notes
        names = [n for n, _ in self.model.named_parameters()]
        if bad := [p for p in cfg.optim.train_only if not any(n.startswith(p) for n in names)]:
            tops = sorted({".".join(n.split(".")[:2]) for n in names})
            raise TdaError(f"optim.train_only: {', '.join(bad)} names no parameter "
                           f"(the modules are {', '.join(tops)})")
        # the crops' channel order is the one the weights track with (NanoTrackConfig.swap_rb)
        self.geo = NanoGeometry(rgb=bool(self.nano_track_config.get("swap_rb", True)), targets=cfg.nano.labels)
        if sets is None and cfg.optim.epochs == 0:
            sets = {"source": [], "target": []}
        self.sets = sets if sets is not None else open_sets(cfg)
        self.da = cfg.da.enabled and bool(self.sets.get("target"))
        if self.da:
            self.actor = NanoTDAActor(cfg, self.geo, self.device, self.model.context_channels)
        else:
            self.actor = NanoBaselineActor(cfg, self.geo, self.device)
        self.discs = self.actor.discs
        self.d_opt = None
        if self.da:
            self.d_opt = torch.optim.Adam(self.discs.parameters(), lr=cfg.da.d_lr, betas=tuple(cfg.da.d_betas))
        self.start_epoch = 0
        self.cache = {}
        self.opt = None
        self._resume_opt_state = None

    @property
    def net(self) -> TCTrackNet:
        return self.model

    @property
    def ddp(self) -> nn.Module | None:
        """The tracker as it runs: the model, or its DDP wrapper (None before the first phase)."""
        return self.actor.net

    # ------------------------------------------------------------------ data
    def _samples(self, domain: str, epoch: int):
        return epoch_samples(self.cfg, self.sets[domain], self.geo, domain, epoch)

    def _my_chunks(self, n: int) -> range:
        return my_chunks(n, self.micro, self.rank, self.world)

    def _loader(self, domain: str, epoch: int):
        """This process's micro-batches of ``domain`` in ``epoch`` (from the feature cache when there is one)."""
        if self.cache:
            return self._cached_batches(domain, epoch)
        length = self.cfg.optim.iters_per_epoch * self.cfg.optim.batch_size
        return micro_batches(self._samples(domain, epoch), self.micro, self._my_chunks(length),
                             self.cfg.data.workers, self.device.type == "cuda")

    def _build_cache(self, domain: str, log) -> None:
        """Epoch 0's samples of ``domain`` as backbone features plus their labels (on the CPU)."""
        ds = self._samples(domain, 0)
        t0 = time.perf_counter()
        self.cache[domain] = cache_features(self.model, ds, self.micro, self.device, self.actor.autocast,
                                            self.cfg.data.workers, self.cfg.optim.feature_cache_half,
                                            self.progress, f"feature cache ({domain})")
        if self.main:
            log(f"feature cache ({domain}): {len(ds)} samples, {cache_gib(self.cache[domain]):.2f} GiB, "
                f"{time.perf_counter() - t0:.0f} s")

    def _cached_batches(self, domain: str, epoch: int):
        return cached_batches(self.cache[domain], epoch, self.cfg.seed, domain, self.micro, self._my_chunks)

    def _to(self, batch: dict) -> dict:
        return to_device(batch, self.device)

    # ------------------------------------------------------------------ phases
    def _set_mode(self, epoch: int) -> None:
        """Which parameters train in ``epoch`` (the others get no gradient), BatchNorm modes."""
        if self.nano:  # NanoTrack has no BatchNorm (the discriminators' train)
            frozen = nano_frozen(self.model, self.cfg, epoch)
            for n, p in self.model.named_parameters():
                p.requires_grad_(n not in frozen)
                if n in frozen:
                    p.grad = None
            self.model.train()
            self.discs.train()
            return
        frozen, bn_eval = frozen_parts(self.model, self.cfg.optim, epoch)
        orphans = orphan_names(self.model, self.cfg.optim, epoch)
        for n, p in self.model.named_parameters():
            p.requires_grad_(n not in frozen)  # really frozen: no gradient is computed or kept
            if n in frozen or (n in self._orphans and n not in orphans):
                # an orphan joining the optimiser starts clean, as the official zero_grad of the
                # rebuilt optimiser clears it before the first step
                p.grad = None
        self._orphan_keep = {k: v for k, v in self._orphan_keep.items() if k in orphans}
        self._orphans = orphans
        set_bn_modes(self.model, self.cfg.optim, bn_eval)
        self.discs.train()

    def _build_optimizer(self, epoch: int) -> None:
        """The tracker's optimiser for ``epoch``'s phase, and the tracker as it runs (DDP-wrapped
        over several processes)."""
        if self.nano:
            self.opt = nano_optimizer(self.model, self.cfg)
        else:
            self.opt = make_optimizer(self.model, self.cfg.optim, orphan_names(self.model, self.cfg.optim, epoch))
        if self.world > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.actor.net = DistributedDataParallel(self.model, device_ids=ids)
        else:
            self.actor.net = self.model

    def _set_lr(self, epoch: int) -> dict[str, float]:
        cfg = self.cfg.optim
        f = tracker_lr_factor(epoch, cfg.epochs, cfg.warmup_epochs, cfg.warmup_start, cfg.lr_end)
        lrs = {}
        for g in self.opt.param_groups:
            g["lr"] = g["initial_lr"] * f
            lrs[f"lr_{g['name']}"] = g["lr"]
        if self.d_opt is not None:
            dlr = discriminator_lr(self.cfg.da.d_lr, epoch, cfg.epochs, self.cfg.da.d_poly)
            for g in self.d_opt.param_groups:
                g["lr"] = dlr
            lrs["lr_disc"] = dlr
        return lrs

    # ------------------------------------------------------------------ one step
    def step(self, source: dict, target: dict | None, last_micro: bool = True) -> dict[str, float]:
        """Forward/backward one micro-batch (gradients accumulate); returns loss values."""
        return self.actor(source, target, last_micro)

    def _allreduce_grads(self, params) -> None:
        if self.world <= 1:
            return
        grads = [p.grad for p in params if p.grad is not None]
        if not grads:
            return
        flat = torch.cat([g.flatten() for g in grads])
        dist.all_reduce(flat)
        flat /= self.world
        i = 0
        for g in grads:
            n = g.numel()
            g.copy_(flat[i:i + n].view_as(g))
            i += n

    def optimizer_step(self, logs: dict) -> bool:
        """Clip and step when every loss is finite and below ``optim.max_loss`` and both
        networks' gradient norms are finite: a finite loss can still have NaN gradients
        (PyTorch's CPU flash-attention backward gives them on AVX2 hosts for huge scores),
        and clipping would spread them into every weight."""
        cfg = self.cfg.optim
        total = logs.get("total", float("nan"))
        ok = math.isfinite(total) and total <= cfg.max_loss and all(
            math.isfinite(v) for k, v in logs.items() if not k.startswith("dacc"))
        if self.world > 1:
            flag = torch.tensor([1.0 if ok else 0.0], device=self.device)
            dist.all_reduce(flag, op=dist.ReduceOp.MIN)
            ok = bool(flag.item() > 0)
        params = [p for g in self.opt.param_groups for p in g["params"]]
        if cfg.legacy_clip:  # the official clip_grad_norm_(model.parameters()): orphans included
            params = [p for p in self.model.parameters() if p.grad is not None]
        d_params = [p for p in self.discs.parameters() if p.grad is not None] if self.d_opt is not None else []
        if ok:
            # DDP averaged the model's gradients and _allreduce_grads the discriminators': every
            # rank sees the same norms and takes the same decision
            norm = torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            if d_params:
                self._allreduce_grads(d_params)
                norm = norm + torch.nn.utils.clip_grad_norm_(d_params, cfg.grad_clip)
            ok = bool(torch.isfinite(norm))
        if ok:
            self.opt.step()
            if d_params:
                self.d_opt.step()
        self._keep_orphans(ok)
        self.opt.zero_grad(set_to_none=True)
        if self.d_opt is not None:
            self.d_opt.zero_grad(set_to_none=True)
        return ok

    def _keep_orphans(self, ok: bool) -> None:
        """The orphans' gradients accumulate over the steps taken; a skipped step (a non-finite
        loss or norm) leaves them as they were (the official code backpropagates no invalid loss)."""
        if not self._orphans:
            return
        named = dict(self.model.named_parameters())
        for n in self._orphans:
            p = named[n]
            if ok:
                if p.grad is not None:
                    self._orphan_keep[n] = p.grad.detach().clone()
            else:
                keep = self._orphan_keep.get(n)
                p.grad = None if keep is None else keep.clone()

    # ------------------------------------------------------------------ checkpoints
    def _state(self, epoch: int) -> dict:
        return {
            "format": TRAIN_FORMAT, "epoch": epoch, "config": to_dict(self.cfg),
            "model": {k: v.detach().cpu() for k, v in self.model.state_dict().items()},
            "discriminators": {k: v.detach().cpu() for k, v in self.discs.state_dict().items()},
            "optimizer": self.opt.state_dict() if self.opt is not None else {},
            "d_optimizer": self.d_opt.state_dict() if self.d_opt is not None else {},
            "torch_rng": torch.get_rng_state(),
            # legacy_clip: the encoder's accumulated gradient (a resume continues it)
            "orphan_grads": {k: v.detach().cpu() for k, v in self._orphan_keep.items()},
        }

    def save(self, epoch: int) -> Path:
        """Both networks after ``epoch`` (1-based count of finished epochs), and a tracking checkpoint."""
        if not self.main:
            return self.out / f"checkpoint_e{epoch}.pt"
        self.out.mkdir(parents=True, exist_ok=True)
        state = self._state(epoch)
        path = self.out / f"checkpoint_e{epoch}.pt"
        atomic_write(path, lambda tmp: torch.save(state, tmp))
        atomic_write(self.out / "last.pt", lambda tmp: torch.save(state, tmp))
        self._save_model(epoch, state["model"])
        return path

    def _save_model(self, epoch: int, model_state: dict | None = None) -> Path:
        """OUT/model.pt: the tracker and how it tracks (the legacy switches of official weights included)."""
        if self.nano:  # a TDA-Nano checkpoint: TDANanoTracker.from_checkpoint tracks with it
            return save_tdanano(self.out / "model.pt", self.model, self.nano_track_config,
                                {"epoch": epoch, "trained_with": "tdatrack train",
                                 "training": {"epoch": epoch, "da": self.da,
                                              "align": self.cfg.da.align if self.da else None,
                                              "discriminator": self.cfg.da.discriminator.kind if self.da else None,
                                              "adv_weight": self.cfg.da.adv_weight if self.da else None,
                                              "seed": self.cfg.seed,
                                              "train_base": self.cfg.nano.train_base,
                                              "train_only": list(self.cfg.optim.train_only),
                                              "pretrained": self.cfg.pretrained}})
        if model_state is None:
            model_state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        tcfg = TrackerConfig(model=self.cfg.model, track=self.cfg.track)
        model_state = {k.replace("module.", ""): v for k, v in model_state.items()}
        return save_checkpoint(self.out / "model.pt", model_state, tcfg,
                               {"epoch": epoch, "trained_with": "tdatrack train", "da": self.da,
                                "discriminator": self.cfg.da.discriminator.kind if self.da else None,
                                "align": self.cfg.da.align if self.da else None,
                                "recipe": self.cfg.recipe, "pretrained": self.cfg.pretrained})

    def _resume(self) -> None:
        path = self.out / "last.pt"
        if not path.is_file():
            raise TdaError(f"--resume: no checkpoint in {self.out} (expected last.pt)")
        try:
            state = torch.load(str(path), map_location="cpu", weights_only=True)
        except Exception as exc:
            raise TdaError(f"cannot read {path}: {str(exc).splitlines()[0][:120]}") from None
        if state.get("format") != TRAIN_FORMAT:
            raise TdaError(f"{path} is not a tdatrack training checkpoint")
        self.model.load_state_dict(state["model"])
        if self.da and state.get("discriminators"):
            self.discs.load_state_dict(state["discriminators"])
            if state.get("d_optimizer"):
                self.d_opt.load_state_dict(state["d_optimizer"])
        self.start_epoch = int(state["epoch"])
        self._resume_opt_state = state.get("optimizer") or None
        torch.set_rng_state(state["torch_rng"])
        orphans = orphan_names(self.model, self.cfg.optim, self.start_epoch)
        named = dict(self.model.named_parameters())
        for k, v in (state.get("orphan_grads") or {}).items():
            if k in orphans:
                named[k].grad = v.to(self.device).clone()
                self._orphan_keep[k] = v.to(self.device).clone()
        self._orphans = orphans

    # ------------------------------------------------------------------ loop
    def train(self, log=print, stop_after: int | None = None) -> Path:
        """Train to the end (or stop after epoch ``stop_after``, as an interrupted run would)."""
        cfg = self.cfg
        opt = cfg.optim
        if self.main:
            for note in self.notes:
                log(note)
        if opt.epochs == 0:  # the start itself: the pretrained weights as a tracking checkpoint
            path = self.out / "model.pt"
            if self.main:
                self.out.mkdir(parents=True, exist_ok=True)
                self._save_model(0)
            if self.world > 1:
                dist.barrier()
            return path
        if self.main:
            self.out.mkdir(parents=True, exist_ok=True)
        csv_path = self.out / "log.csv"
        writer = None
        tb = None
        if self.main:
            try:
                from torch.utils.tensorboard import (
                    SummaryWriter,  # optional: TensorBoard may be missing
                )

                tb = SummaryWriter(str(self.out / "tb"))
            except Exception:
                tb = None
        last = None
        end = opt.epochs if stop_after is None else min(opt.epochs, stop_after)
        for epoch in range(self.start_epoch, end):
            self._set_mode(epoch)
            if opt.feature_cache and not self.cache:
                for domain in ("source", "target") if self.da else ("source",):
                    self._build_cache(domain, log)
            phase_change = epoch == opt.freeze_epochs and not opt.train_only  # train_only has one phase
            if self.nano:  # TDA-Nano's second phase: NanoTrack's own parameters join
                phase_change = phase_change and nano_base_trains(cfg, epoch)
            if self.opt is None or phase_change:
                self._build_optimizer(epoch)
                # a resume inside a phase continues its momentum; the phase change resets it
                if self._resume_opt_state is not None and not phase_change:
                    self.opt.load_state_dict(self._resume_opt_state)
                self._resume_opt_state = None
            lrs = self._set_lr(epoch)
            src_iter = iter(self._loader("source", epoch))
            tgt_iter = iter(self._loader("target", epoch)) if self.da else None
            bar = tqdm(range(opt.iters_per_epoch), desc=f"epoch {epoch + 1}/{opt.epochs}", disable=not self.progress,
                       leave=False)
            t0 = time.perf_counter()
            skipped = 0
            for it in bar:
                logs: dict[str, float] = {}
                for micro in range(opt.accumulate):
                    s = self._to(next(src_iter))
                    t = self._to(next(tgt_iter)) if tgt_iter is not None else None
                    step_logs = self.step(s, t, last_micro=micro == opt.accumulate - 1)
                    for k, v in step_logs.items():
                        logs[k] = logs.get(k, 0.0) + v / opt.accumulate
                if not self.optimizer_step(logs):
                    skipped += 1
                bar.set_postfix({k: f"{logs[k]:.3f}" for k in ("total", "adv", "d_loss") if k in logs})
                if self.main and (it % cfg.log_every == 0 or it == opt.iters_per_epoch - 1):
                    row = {"epoch": epoch + 1, "iter": it + 1, "time": round(time.perf_counter() - t0, 3), **lrs, **logs}
                    if writer is None:
                        new = not csv_path.exists()
                        fh = open(csv_path, "a", newline="")
                        writer = csv.DictWriter(fh, fieldnames=list(row), extrasaction="ignore")
                        if new:
                            writer.writeheader()
                    writer.writerow(row)
                    fh.flush()
                    if tb is not None:
                        step = epoch * opt.iters_per_epoch + it
                        for k, v in row.items():
                            if k not in ("epoch", "iter"):
                                tb.add_scalar(k, v, step)
            bar.close()
            if self.main:
                msg = (f"epoch {epoch + 1}/{opt.epochs}: loss {logs.get('total', float('nan')):.4f}"
                       + (f", adv {logs['adv']:.4f}, D {logs['d_loss']:.4f}" if "adv" in logs else "")
                       + f", {time.perf_counter() - t0:.0f} s" + (f", {skipped} steps skipped" if skipped else ""))
                log(msg)
            if (epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == opt.epochs:
                last = self.save(epoch + 1)  # the last epoch included
        if writer is not None:
            fh.close()
        if tb is not None:
            tb.close()
        if self.world > 1:
            dist.barrier()
        return last if last is not None else self.out / "last.pt"
