"""Stage 2: the inverse generator Gen^-1 (eq. 2) on positives, with Gen and Dis fixed.

Minimises (1 - lambda) mean|X - Gen(z)| + lambda mean|f(X) - f(Gen(z))| with z = Gen^-1(X) over the GAN pool
(train-split auto-positives and their flipped twins), lambda = 0.1 by default. Gen and Dis run in eval mode
(batch-norm running statistics, as at inference) with frozen weights; only Gen^-1 learns. Writes
``RUN_DIR/invgen/checkpoint.pt``, which records the token of the GAN it was trained against.
"""

from __future__ import annotations

from training.checkpoint import build_module, load_checkpoint, new_checkpoint
from training.data import augment, gan_training_pool, shuffled_batches
from training.errors import CheckpointError, TrainingDataError
from training.gan_step import InvGenStep, StepOptions, make_adam
from training.loop import Log, StageResult, default_log, run_steps, stage_complete
from training.model import Discriminator, Generator, InverseGenerator
from training.run import RunContext
from training.runtime import busy_warning, make_runtime, seed_everything


def train_invgen(ctx: RunContext, *, restart: bool = False, log: Log = default_log) -> StageResult:
    """Train (or resume) Gen^-1 of a run; needs the GAN stage.

    Raises:
        CheckpointError: no GAN checkpoint, or the existing Gen^-1 belongs to another GAN.
        TrainingDataError: the GAN pool is missing or too small.
    """
    cfg = ctx.config
    gan = load_checkpoint(ctx.run.gan_checkpoint, "gan")
    path = ctx.run.invgen_checkpoint
    if path.exists() and not restart:
        ckpt = load_checkpoint(path, "invgen")
        if ckpt.extra.get("gan_token") != gan.token:
            raise CheckpointError(path, "Gen^-1 was trained against another GAN",
                                  "run `gonogo-train invgen --restart`")
        if stage_complete(ckpt, cfg.invgen.steps, cfg.invgen.budget_s):
            result = StageResult("invgen", path, ckpt.step, ckpt.elapsed_s, 0.0, True, True,
                                 {k: v[-1] for k, v in ckpt.history.items() if v},
                                 planned_steps=cfg.invgen.steps, budget_s=cfg.invgen.budget_s)
            log(result.summary())
            return result
        log(f"invgen: resuming at step {ckpt.step} ({ckpt.elapsed_s:.0f} s trained)")
        ckpt.config = cfg.to_dict()
    else:
        ckpt = new_checkpoint("invgen", cfg)
        ckpt.extra = {"gan_token": gan.token, "gan_step": gan.step}
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    gen_seed = seed_everything(cfg.seed + 1 + ckpt.step)
    selected = gan_training_pool(ctx.dataset, cfg.model.image_size, cfg.gan, cfg.seed)
    pool, kept = selected.pool, f" ({selected.note})" if selected.note else ""
    # a_th's positives: never in this stage's pool, over every resumption
    prior = ckpt.extra.get("threshold_ids")
    threshold_ids = sorted(set(selected.threshold_ids) & set(prior)) if prior is not None \
        else list(selected.threshold_ids)
    if len(pool) < 2:
        raise TrainingDataError(ctx.dataset.gan_pool, f"only {len(pool)} image(s) in the GAN pool",
                                "ingest more driving (auto-positive frames)")
    bs = min(cfg.invgen.batch_size, len(pool))
    gen = build_module(gan, "generator")
    dis = build_module(gan, "discriminator")
    assert isinstance(gen, Generator) and isinstance(dis, Discriminator)
    for m in (gen, dis):
        rt.prepare(m)
        m.eval()
        for p in m.parameters():
            p.requires_grad_(False)
    inv = InverseGenerator(cfg.model)
    if ckpt.modules:
        inv.load_state_dict(ckpt.modules["invgen"])
    rt.prepare(inv)
    inv.train()
    opt = make_adam(inv.parameters(), cfg.invgen.lr, cfg.invgen.beta1, rt.device)
    if ckpt.optimizers:
        opt.load_state_dict(ckpt.optimizers["invgen"])
    lam = cfg.invgen.lam
    if (busy := busy_warning()) is not None:
        log(f"warning: {busy}")
    log(f"invgen: {len(pool)} positives{kept}, batch {bs}, lambda {lam}, {rt.description}")
    batches = shuffled_batches(pool.images, bs, gen_seed)
    # the step of eq. 2, built once (training.gan_step: fused Adam, the runtime's memory format)
    inv_step = InvGenStep(inv, gen, dis, opt, rt, lam=lam, options=StepOptions.for_runtime(rt, compile=cfg.gan.compile))

    def step(_: int) -> dict[str, float]:
        batch = next(batches)
        if cfg.augment.on("invgen"):
            batch = augment(batch, cfg.augment, gen_seed)
        loss, loss_r, loss_d = inv_step(batch).tolist()
        return {"loss": loss, "residual": loss_r, "feature_residual": loss_d}

    def sync() -> None:
        ckpt.modules = {"invgen": {k: v.detach().cpu() for k, v in inv.state_dict().items()}}
        ckpt.optimizers = {"invgen": opt.state_dict()}
        ckpt.extra = {**ckpt.extra, "pool_size": len(pool), "pool_note": selected.note, "batch_size": bs,
                      "runtime": rt.description, "threshold_ids": threshold_ids}

    return run_steps(ckpt, path, stage="invgen", steps=cfg.invgen.steps, budget_s=cfg.invgen.budget_s,
                     checkpoint_every_s=cfg.invgen.checkpoint_every_s, batch_size=bs, step_fn=step,
                     sync_state=sync, log=log)
