"""Stage 1: the DCGAN (eq. 1) on ``sets/train/gan_pool.parquet``.

The discriminator learns real (pool) vs generated images with the softmax cross-entropy of its two logits;
the generator the non-saturating objective (make Dis call its images real). Adam (lr 2e-4, beta1 0.5),
batch 100. Writes ``RUN_DIR/gan/checkpoint.pt`` (resumable) and a sample grid figure.
"""

from __future__ import annotations

import torch

from training.checkpoint import load_checkpoint, new_checkpoint
from training.data import augment, gan_training_pool, shuffled_batches
from training.errors import TrainingDataError
from training.gan_step import DcganStep, StepOptions, make_adam
from training.loop import Log, StageResult, default_log, run_steps, stage_complete
from training.model import Discriminator, Generator
from training.run import RunContext
from training.runtime import busy_warning, make_runtime, seed_everything


def train_gan(ctx: RunContext, *, restart: bool = False, log: Log = default_log) -> StageResult:
    """Train (or resume) the GAN of a run.

    Args:
        ctx: the opened run (:func:`training.run.open_run`).
        restart: ignore an existing checkpoint and train from scratch.
        log: where status lines go.

    Raises:
        TrainingDataError: the GAN pool is missing or too small.
    """
    cfg = ctx.config
    path = ctx.run.gan_checkpoint
    if path.exists() and not restart:
        ckpt = load_checkpoint(path, "gan")
        if stage_complete(ckpt, cfg.gan.steps, cfg.gan.budget_s):
            result = StageResult("gan", path, ckpt.step, ckpt.elapsed_s, 0.0, True, True,
                                 {k: v[-1] for k, v in ckpt.history.items() if v},
                                 planned_steps=cfg.gan.steps, budget_s=cfg.gan.budget_s)
            log(result.summary())
            return result
        log(f"gan: resuming at step {ckpt.step} ({ckpt.elapsed_s:.0f} s trained)")
        ckpt.config = cfg.to_dict()  # same architecture (open_run checks it); steps/budget may change
    else:
        ckpt = new_checkpoint("gan", cfg)
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    gen_seed = seed_everything(cfg.seed + ckpt.step)
    selected = gan_training_pool(ctx.dataset, cfg.model.image_size, cfg.gan, cfg.seed)
    pool, kept = selected.pool, f" ({selected.note})" if selected.note else ""
    # a_th's positives: never in this stage's pool, over every resumption
    prior = ckpt.extra.get("threshold_ids")
    threshold_ids = sorted(set(selected.threshold_ids) & set(prior)) if prior is not None \
        else list(selected.threshold_ids)
    if len(pool) < 2:
        raise TrainingDataError(ctx.dataset.gan_pool, f"only {len(pool)} image(s) in the GAN pool",
                                "ingest more driving (auto-positive frames)")
    bs = min(cfg.gan.batch_size, len(pool))
    if (busy := busy_warning()) is not None:
        log(f"warning: {busy}")
    log(f"gan: {len(pool)} pool images{kept} at {cfg.model.image_size}x{cfg.model.image_size}, batch {bs}, "
        f"{rt.description}")
    gen = Generator(cfg.model)
    dis = Discriminator(cfg.model)
    if ckpt.modules:
        gen.load_state_dict(ckpt.modules["generator"])
        dis.load_state_dict(ckpt.modules["discriminator"])
    rt.prepare(gen)
    rt.prepare(dis)
    gen.train()
    dis.train()
    opt_g = make_adam(gen.parameters(), cfg.gan.lr, cfg.gan.beta1, rt.device)
    opt_d = make_adam(dis.parameters(), cfg.gan.lr, cfg.gan.beta1, rt.device)
    if ckpt.optimizers:
        opt_g.load_state_dict(ckpt.optimizers["generator"])
        opt_d.load_state_dict(ckpt.optimizers["discriminator"])
    # the step of eq. 1, built once (training.gan_step: fused Adam, the runtime's memory format)
    dcgan = DcganStep(gen, dis, opt_g, opt_d, rt, real_label=cfg.gan.real_label,
                      options=StepOptions.for_runtime(rt, compile=cfg.gan.compile))
    batches = shuffled_batches(pool.images, bs, gen_seed)

    def step(_: int) -> dict[str, float]:
        batch = next(batches)
        if cfg.augment.on("gan"):
            batch = augment(batch, cfg.augment, gen_seed)
        loss_d, loss_g, d_real = dcgan(batch, torch.randn(bs, cfg.model.nz, generator=gen_seed)).tolist()
        return {"loss_d": loss_d, "loss_g": loss_g, "d_acc_real": d_real}

    def sync() -> None:
        ckpt.modules = {"generator": {k: v.detach().cpu() for k, v in gen.state_dict().items()},
                        "discriminator": {k: v.detach().cpu() for k, v in dis.state_dict().items()}}
        ckpt.optimizers = {"generator": opt_g.state_dict(), "discriminator": opt_d.state_dict()}
        ckpt.extra = {**ckpt.extra, "pool_size": len(pool), "pool_note": selected.note, "batch_size": bs,
                      "runtime": rt.description, "threshold_ids": threshold_ids}

    return run_steps(ckpt, path, stage="gan", steps=cfg.gan.steps, budget_s=cfg.gan.budget_s,
                     checkpoint_every_s=cfg.gan.checkpoint_every_s, batch_size=bs, step_fn=step, sync_state=sync,
                     log=log)
