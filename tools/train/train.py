"""Trains the placement proposal network or the stability classifier on CPU (or CUDA), time-bounded.

Owns: the training loop (Adam, lr 1e-3 with the paper's warm-up and x0.9 decay), validation on the
train split's validation slice, checkpoints (`latest.pt`, `best.pt`), resumption, the progress line
and `log.csv`. Must not touch: the test split (refused), network and loss definitions.

    python tools/train/train.py proposal   --data out/ds-train --out out/train/proposal   --minutes 20
    python tools/train/train.py classifier --data out/ds-train --out out/train/classifier --minutes 25
    python tools/train/train.py classifier-finetune --data out/ds-train --out out/train/classifier-ft \
        --init-onnx models/placement-classifier.onnx --judged out/hard/judged.jsonl --lr 2e-4 --minutes 20
    [--epochs E] [--batch B] [--seed S] [--threads T] [--resume] [--device cpu|cuda]

`classifier-finetune` (finetune.py) continues an exported classifier on the placer's judged placements.
Stops cleanly at --minutes (wall time of this run plus earlier runs when resuming) or after --epochs.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import losses as L  # noqa: E402
import finetune  # noqa: E402
import nets  # noqa: E402

DEFAULTS = {
    "proposal": {"batch": 8, "val_every": 200, "poses": 128},
    "classifier": {"batch": 32, "val_every": 100, "poses": 0},
    "classifier-finetune": {"batch": 32, "val_every": 200, "poses": 0},
}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="Train a placement network (see the module docstring).")
    p.add_argument("model", choices=["proposal", "classifier", "classifier-finetune"])
    p.add_argument("--data", required=True, help="a train-split dataset folder (regrasp dataset generate)")
    p.add_argument("--out", required=True, help="output folder: latest.pt, best.pt, log.csv, args.json")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock budget (all runs of --resume together)")
    p.add_argument("--epochs", type=float, default=None, help="epochs over the training items / candidates")
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument("--resume", action="store_true", help="continue from OUT/latest.pt")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--poses", type=int, default=None, help="proposal: predicted poses per item (paper 128)")
    p.add_argument("--val-every", type=int, default=None, help="steps between validations (and checkpoints)")
    p.add_argument("--val-size", type=int, default=768, help="classifier: validation candidates (fixed, seeded)")
    p.add_argument("--print-every", type=int, default=20)
    p.add_argument("--init-onnx", default=None, help="classifier-finetune: the exported classifier to start from")
    p.add_argument("--judged", default=None, help="classifier-finetune: regrasp eval placement --judged-out file")
    p.add_argument("--cache", default=None, help="FPS cache folder (default: OUT/../cache)")
    args = p.parse_args(argv)
    for key, value in DEFAULTS[args.model].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.minutes is None and args.epochs is None:
        p.error("give --minutes and/or --epochs")
    return args


class Schedule:
    """Paper schedule: linear warm-up from lr/3 over min(500, 5 % of an epoch's steps), then lr, then x0.9
    after `decay_at` of the run (fraction of the planned steps, or of the time budget)."""

    def __init__(self, lr: float, steps_per_epoch: int, decay_at: float):
        self.lr, self.decay_at = lr, decay_at
        self.warmup = max(1, min(500, int(0.05 * steps_per_epoch)))

    def __call__(self, step: int, progress: float) -> float:
        lr = self.lr * (1.0 / 3.0 + (2.0 / 3.0) * min(1.0, step / self.warmup))
        return lr * (0.9 if progress >= self.decay_at else 1.0)


def seed_everything(seed: int) -> np.random.Generator:
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def to_tensors(batch: dict, device) -> dict:
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in batch.items()}


# ---------------------------------------------------------------------------------------------------


class ProposalTask:
    name = "proposal"

    def __init__(self, data: D.TrainData, args):
        self.data, self.args = data, args
        self.items = data.train_items
        self.net = nets.ProposalNet()
        val = [D.proposal_sample(data, r, None, train=False) for r in data.val_items]
        self.val = val
        noise = np.random.default_rng(12345).normal(size=(args.poses, 3)).astype(np.float32)
        noise[0] = 0.0
        self.val_noise = noise

    def units(self) -> int:
        return len(self.items)

    def batch(self, order, rng):
        recs = [self.items[i] for i in order]
        return D.collate_proposal([D.proposal_sample(self.data, r, rng, train=True) for r in recs])

    def loss(self, batch, rng, device):
        t = to_tensors(batch, device)
        noise = torch.from_numpy(rng.normal(size=(len(t["object"]), self.args.poses, 3)).astype(np.float32)).to(device)
        pred = self.net(t["object"], t["support"], noise)
        mean, second = L.point_moments(t["clean"])
        return L.proposal_loss(pred, t["targets"], t["mask"], mean, second)

    @torch.no_grad()
    def validate(self, device) -> dict:
        """Eq. 1 on the validation items (views 0+1, fixed noise with a zero first row), and the RMS point
        distance from each ground-truth pose to its nearest prediction (mean min distance, m) and back."""
        self.net.eval()
        losses, g2p_rms, p2g_rms = [], [], []
        for i in range(0, len(self.val), 8):
            b = D.collate_proposal(self.val[i : i + 8])
            t = to_tensors(b, device)
            noise = torch.from_numpy(np.tile(self.val_noise, (len(b["object"]), 1, 1))).to(device)
            pred = self.net(t["object"], t["support"], noise)
            mean, second = L.point_moments(t["clean"])
            loss, _ = L.proposal_loss(pred, t["targets"], t["mask"], mean, second)
            losses.append(float(loss) * len(b["object"]))
            cost = L.pose_costs(pred, t["targets"], mean, second).clamp_min(0).sqrt()
            for j in range(len(b["object"])):
                m = t["mask"][j]
                c = cost[j][:, m]
                g2p_rms.append(float(c.min(0).values.mean()))
                p2g_rms.append(float(c.min(1).values.mean()))
        self.net.train()
        return {
            "val_loss": sum(losses) / len(self.val),
            "val_gt_to_pred_m": float(np.mean(g2p_rms)),
            "val_pred_to_gt_m": float(np.mean(p2g_rms)),
        }

    @staticmethod
    def better(new: dict, old: dict | None) -> bool:
        return old is None or new["val_loss"] < old["val_loss"]


class ClassifierTask:
    name = "classifier"

    def __init__(self, data: D.TrainData, args):
        self.data, self.args = data, args
        self.items = D.classifier_candidates(data.train_items)
        self.net = nets.ClassifierNet()
        val_all = D.classifier_candidates(data.val_items)
        pick = np.random.default_rng(777).permutation(len(val_all))[: args.val_size]
        self.val = D.collate_classifier(
            [D.classifier_sample(data, *val_all[i], None, train=False) for i in sorted(pick)]
        )

    def units(self) -> int:
        return len(self.items)

    def batch(self, order, rng):
        return D.collate_classifier([D.classifier_sample(self.data, *self.items[i], rng, train=True) for i in order])

    def loss(self, batch, rng, device):
        t = to_tensors(batch, device)
        return L.classifier_loss(self.net(t["points"]), t)

    @torch.no_grad()
    def validate(self, device) -> dict:
        self.net.eval()
        logits, total = [], 0.0
        n = len(self.val["stable"])
        for i in range(0, n, 64):
            t = to_tensors({k: v[i : i + 64] for k, v in self.val.items()}, device)
            out = self.net(t["points"])
            loss, _ = L.classifier_loss(out, t)
            total += float(loss) * len(t["stable"])
            logits.append(out["stable_logit"].cpu().numpy())
        self.net.train()
        logits = np.concatenate(logits)
        metrics = {f"val_{k}": v for k, v in L.classifier_metrics(self.val["stable"], logits).items()}
        bce = torch.nn.functional.binary_cross_entropy_with_logits(
            torch.from_numpy(logits), torch.from_numpy(self.val["stable"])
        )
        metrics.update({"val_loss": total / n, "val_stable_bce": float(bce)})
        return metrics

    @staticmethod
    def better(new: dict, old: dict | None) -> bool:
        return old is None or new["val_stable_bce"] < old["val_stable_bce"]


# ---------------------------------------------------------------------------------------------------


def save(path: str, state: dict) -> None:
    tmp = path + ".tmp"
    torch.save(state, tmp)
    os.replace(tmp, path)


def main(argv=None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    os.makedirs(args.out, exist_ok=True)
    rng = seed_everything(args.seed)
    cache = args.cache or os.path.join(os.path.dirname(os.path.abspath(args.out)), "cache")
    data = D.TrainData(args.data, cache_dir=cache)
    tasks = {"proposal": ProposalTask, "classifier": ClassifierTask, "classifier-finetune": finetune.FinetuneTask}
    task = tasks[args.model](data, args)
    task.net.to(device)
    opt = torch.optim.Adam(task.net.parameters(), lr=args.lr, betas=(0.9, 0.999), weight_decay=0.0)
    steps_per_epoch = max(1, task.units() // args.batch)
    schedule = Schedule(args.lr, steps_per_epoch, 0.95 if args.model == "proposal" else 0.8)
    step, epoch, pos, elapsed_before, best = 0, 0, 0, 0.0, None
    order = rng.permutation(task.units())
    latest = os.path.join(args.out, "latest.pt")
    if args.resume and os.path.isfile(latest):
        state = torch.load(latest, map_location=device, weights_only=False)
        task.net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step, epoch, pos, elapsed_before = state["step"], state["epoch"], state["pos"], state["elapsed_s"]
        best = state.get("best_metrics")
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        order = state["order"] if len(state["order"]) == task.units() else rng.permutation(task.units())
        pos = pos if len(state["order"]) == task.units() else 0
        print(f"resumed from {latest} at step {step} ({elapsed_before / 60:.1f} min)", flush=True)
    info = {
        "model": args.model,
        "architecture": nets.ARCHITECTURE,
        "parameters": nets.count_parameters(task.net),
        "seed": args.seed,
        "dataset": os.path.abspath(args.data),
        "dataset_generator_version": data.dataset.manifest.get("generator_version"),
        "dataset_seed": data.dataset.manifest.get("seed"),
        "dataset_items": len(data.records),
        "train_items": len(data.train_items),
        "val_items": len(data.val_items),
        "train_units": task.units(),
        "args": vars(args),
        "torch": torch.__version__,
    }
    with open(os.path.join(args.out, "args.json"), "w", encoding="utf-8") as f:
        json.dump(info, f, indent=1)
    print(
        f"{args.model}: {info['parameters']} parameters, {task.units()} training units, batch {args.batch}, "
        f"seed {args.seed}, threads {args.threads}, device {args.device}",
        flush=True,
    )
    log_path = os.path.join(args.out, "log.csv")
    new_log = not (args.resume and os.path.isfile(log_path))
    log_file = open(log_path, "w" if new_log else "a", newline="", encoding="utf-8")
    writer = None
    budget = None if args.minutes is None else args.minutes * 60.0
    max_steps = None if args.epochs is None else int(args.epochs * steps_per_epoch)
    start = time.time()
    window: list[float] = []

    def elapsed() -> float:
        return elapsed_before + time.time() - start

    def progress() -> float:
        fractions = []
        if budget:
            fractions.append(elapsed() / budget)
        if max_steps:
            fractions.append(step / max_steps)
        return max(fractions)

    def checkpoint(metrics: dict) -> None:
        nonlocal best, writer
        is_best = task.better(metrics, best)
        if is_best:
            best = dict(metrics, step=step)
        state = {
            "model": task.net.state_dict(),
            "optimizer": opt.state_dict(),
            "step": step,
            "epoch": epoch,
            "pos": pos,
            "order": order,
            "elapsed_s": elapsed(),
            "metrics": metrics,
            "best_metrics": best,
            "numpy_rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "info": info,
        }
        save(latest, state)
        if is_best:
            save(os.path.join(args.out, "best.pt"), state)
        row = {"step": step, "epoch": round(step / steps_per_epoch, 3), "elapsed_s": round(elapsed(), 1)}
        row.update({"lr": schedule(step, progress()), "train_loss": float(np.mean(window)) if window else ""})
        row.update({k: round(v, 6) if isinstance(v, float) else v for k, v in metrics.items()})
        row["best"] = int(is_best)
        if writer is None:
            writer = csv.DictWriter(log_file, fieldnames=list(row))
            if new_log:
                writer.writeheader()
        writer.writerow(row)
        log_file.flush()
        shown = " ".join(f"{k}={v:.4g}" for k, v in metrics.items())
        print(f"[val] step {step} {shown}{' (best)' if is_best else ''} {elapsed() / 60:.1f} min", flush=True)

    if args.model == "classifier-finetune" and step == 0:
        checkpoint(task.validate(device))  # the starting classifier's figures: row 0 of log.csv
    while True:
        if (budget and elapsed() >= budget) or (max_steps and step >= max_steps):
            break
        if pos + args.batch > len(order):
            epoch += 1
            order, pos = rng.permutation(task.units()), 0
        idx = order[pos : pos + args.batch]
        pos += args.batch
        lr = schedule(step, progress())
        for g in opt.param_groups:
            g["lr"] = lr
        batch = task.batch(idx, rng)
        loss, parts = task.loss(batch, rng, device)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        window.append(float(loss.detach()))
        window = window[-args.print_every :]
        if step % args.print_every == 0:
            shown = " ".join(f"{k}={v:.4g}" for k, v in parts.items())
            print(
                f"step {step} ep {epoch} loss {np.mean(window):.5g} ({shown}) lr {lr:.2e} {elapsed() / 60:.1f} min",
                flush=True,
            )
        if step % args.val_every == 0:
            checkpoint(task.validate(device))
    checkpoint(task.validate(device))
    log_file.close()
    print(f"done: step {step}, {elapsed() / 60:.1f} min, best {json.dumps(best)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
