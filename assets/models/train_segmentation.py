#!/usr/bin/env python3
"""Train the shipped pepper / peduncle / stem segmentation model from scratch on a simulator dataset.

Usage (a separate virtual environment; ultralytics pulls torch, ~6 GB installed):

    python3 -m venv yolo-venv && yolo-venv/bin/pip install ultralytics onnx onnxslim
    ./run sim dataset --out data/sim --images 300 --seed 1
    yolo-venv/bin/python assets/models/train_segmentation.py --data data/sim --epochs 30

It trains YOLO11n-seg from its architecture file (no pretrained weights are downloaded) on the
dataset's `full/` frames and `fine/` fruit crops together (both label pepper = 0, peduncle = 1 and
stem = 2, the plant's stems and side branches), so one model serves both the single-model set-up,
the paper's crop-based peduncle stage and the harvester's perceived plant. Then it
exports ONNX (opset 18, fixed input size; ultralytics writes names, stride and imgsz into the
metadata) to --out and prints mask mAP50 per class on the dataset's validation split.

To fine-tune on real images (the VADER dataset or your own), point --data at a folder with the same
layout and pass --weights with the .pt this script leaves under --project and --lr0 0.001.

--from-onnx starts from an exported model instead (the shipped one, whose .pt is not kept), so a
class can be added without training the rest again: the ONNX holds each convolution with its batch
norm folded in, and `warm_start` undoes the fold. Each batch norm is given the statistics its input
has on a batch of training images (the mean and variance the trainer's batches will show) and the
scale and shift that map them back to the folded convolution's output, so the rebuilt network
computes what the ONNX computes, in evaluation and at the first training step alike. A class the
ONNX lacks starts from ultralytics' initial head rows; the others keep theirs.

--layouts full trains on the whole frames alone (the frame model: its fruit and stems are what
the harvester uses it for), --layouts fine on the crops alone (the peduncle model).

--resume continues the run under --project from its last epoch's checkpoint
(`train/weights/last.pt`, written after every epoch), with the settings it was started with: a
run stopped by the end of a session goes on in the next.

--export-only evaluates and exports --weights without training (a run stopped early: its
`train/weights/best.pt` under --project); --val-data adds the mAP50 table on another dataset's
validation frames (the README's figures are on the seed-1 export's).
"""

import argparse
import os
import pathlib
import random
import shutil
import sys


def warm_start(onnx_path: pathlib.Path, yaml: str, nc: int, images: list[pathlib.Path], imgsz: int, out: pathlib.Path) -> None:
    """Writes to `out` a checkpoint of the architecture `yaml` with `nc` classes whose weights are the
    exported model's at `onnx_path`, batch norms recalibrated on `images` (see the module doc)."""
    import numpy as np
    import onnx
    import torch
    from onnx import numpy_helper
    from PIL import Image
    from ultralytics.nn.tasks import SegmentationModel

    folded = {t.name: torch.from_numpy(numpy_helper.to_array(t).copy()) for t in onnx.load(str(onnx_path)).graph.initializer}
    model = SegmentationModel(yaml, nc=nc, verbose=False)
    used = set()

    def take(name: str, target: torch.Tensor) -> None:
        source = folded[name]
        if source.shape == target.shape:
            target.copy_(source)
        elif source.shape[1:] == target.shape[1:] and source.shape[0] < target.shape[0]:
            target[: source.shape[0]].copy_(source)  # a class head with fewer classes: keep the new rows
        else:
            raise SystemExit(f"error: {name} is {tuple(source.shape)} in the ONNX, {tuple(target.shape)} in {yaml}")
        used.add(name)

    norms = {}
    with torch.no_grad():
        for name, module in model.named_modules():
            if hasattr(module, "conv") and isinstance(getattr(module, "bn", None), torch.nn.BatchNorm2d):
                take(f"{name}.conv.weight", module.conv.weight)
                bias = torch.zeros(module.bn.num_features)
                take(f"{name}.conv.bias", bias)
                bn = module.bn
                # Neutral first: with mean 0 and variance 1 the layer outputs the folded one's result.
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0)
                bn.weight.fill_((1.0 + bn.eps) ** 0.5)
                bn.bias.copy_(bias)
                norms[name] = (bn, bias)
        for key, value in model.state_dict().items():
            owner = key.rsplit(".", 1)[0]
            if owner.endswith(".bn") or (owner.endswith(".conv") and owner[: -len(".conv")] in norms):
                continue
            if key in folded:
                take(key, value)
    unused = [n for n, t in folded.items() if n.startswith("model.") and n not in used and t.ndim > 0]
    if unused:
        raise SystemExit(f"error: ONNX weights with no place in {yaml}: {unused[:5]}")

    # Each norm's input statistics on real frames, with every layer before it already exact.
    batch = []
    for path in images:
        # Letterboxed as ultralytics feeds its model: the long side to imgsz, grey (114) padding.
        image = Image.open(path).convert("RGB")
        scale = imgsz / max(image.size)
        image = image.resize((round(image.width * scale), round(image.height * scale)))
        canvas = Image.new("RGB", (imgsz, imgsz), (114, 114, 114))
        canvas.paste(image, ((imgsz - image.width) // 2, (imgsz - image.height) // 2))
        batch.append(torch.from_numpy(np.asarray(canvas, dtype=np.float32) / 255.0).permute(2, 0, 1))
    stats = {}
    hooks = [bn.register_forward_hook(lambda m, inp, _out, n=name: stats.__setitem__(n, (inp[0].mean((0, 2, 3)), inp[0].var((0, 2, 3), unbiased=False)))) for name, (bn, _) in norms.items()]
    model.eval()
    with torch.no_grad():
        model(torch.stack(batch))
    for hook in hooks:
        hook.remove()
    with torch.no_grad():
        for name, (bn, bias) in norms.items():
            mean, var = stats[name]
            bn.running_mean.copy_(mean)
            bn.running_var.copy_(var)
            bn.weight.copy_((var + bn.eps).sqrt())
            bn.bias.copy_(mean + bias)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Ultralytics reads the task from the checkpoint's training arguments (else it guesses detect).
    model.args = {"task": "segment", "imgsz": imgsz}
    torch.save({"model": model, "epoch": -1, "train_args": {"task": "segment", "imgsz": imgsz}}, out)
    print(f"warm start: {len(used)} tensors from {onnx_path.name}, {len(norms)} batch norms on {len(batch)} frames -> {out}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", required=True, type=pathlib.Path, help="output folder of `vader sim dataset`")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--imgsz", type=int, default=320)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--weights", default=None, help="start from these weights (.pt) instead of scratch")
    parser.add_argument("--from-onnx", type=pathlib.Path, default=None, help="start from an exported model (see above)")
    parser.add_argument("--export-only", action="store_true", help="no training: evaluate and export --weights")
    parser.add_argument("--layouts", default="full,fine", help="the dataset layouts trained on: full, fine or both (comma-separated)")
    parser.add_argument("--resume", action="store_true", help="continue the run under --project from its last checkpoint")
    parser.add_argument("--val-data", type=pathlib.Path, default=None, help="report mask mAP50 on this dataset's full/ validation frames too")
    parser.add_argument("--lr0", type=float, default=None, help="initial learning rate (fine-tuning: 0.001)")
    parser.add_argument("--project", type=pathlib.Path, default=pathlib.Path("runs/vader-seg"))
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path(__file__).with_name("pepper_seg.onnx"))
    args = parser.parse_args()

    # Offline and quiet: no downloads, settings kept next to the run.
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_CONFIG_DIR", str(args.project / "config"))
    from ultralytics import YOLO  # imported late so the environment above applies

    data = args.data.resolve()
    layouts = [layout.strip() for layout in args.layouts.split(",") if layout.strip()]
    if not layouts or any(layout not in ("full", "fine") for layout in layouts):
        print(f"error: --layouts takes full, fine or both, not {args.layouts!r}", file=sys.stderr)
        return 1
    for layout in ("full", *layouts):
        if not (data / layout / "images" / "train").is_dir():
            print(f"error: {data / layout} is not a dataset layout; run `vader sim dataset --out {data}` first", file=sys.stderr)
            return 1
    spec = args.project / "data.yaml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    # Validation (which picks the best epoch) on whole frames, unless only crops are trained
    # on: the crop model is judged where it runs.
    val = "fine" if layouts == ["fine"] else "full"
    spec.write_text(
        f"# {' and '.join(layouts)} layouts, all three classes\n"
        f"path: {data}\n"
        f"train: [{', '.join(f'{layout}/images/train' for layout in layouts)}]\n"
        f"val: {val}/images/val\n"
        "names:\n  0: pepper\n  1: peduncle\n  2: stem\n"
    )

    if args.resume:
        last = args.project / "train" / "weights" / "last.pt"
        if not last.is_file():
            print(f"error: {last} does not exist: nothing to resume", file=sys.stderr)
            return 1
        model = YOLO(str(last), task="segment")
        model.train(resume=True)
        # The best epoch, as a finished run's export takes.
        model = YOLO(str(args.project / "train" / "weights" / "best.pt"), task="segment")
        return finish(model, args, spec)
    if args.from_onnx:
        # The batch norms' statistics on the images the model will be trained on.
        frames = sorted((data / layouts[0] / "images" / "train").glob("*.png"))
        random.Random(0).shuffle(frames)
        args.weights = str(args.project / "warm_start.pt")
        warm_start(args.from_onnx, "yolo11n-seg.yaml", 3, frames[:64], args.imgsz, pathlib.Path(args.weights))
    model = YOLO(args.weights or "yolo11n-seg.yaml", task="segment")
    if not args.export_only:
        train(model, args, spec)
    return finish(model, args, spec)


def finish(model, args, spec: pathlib.Path) -> int:
    """Reports `model`'s mask mAP50 (on --data's and --val-data's validation frames) and exports
    it to --out."""
    report(model, spec, args.imgsz)
    if args.val_data:
        held_out = args.project / "val_data.yaml"
        held_out.write_text(
            f"path: {args.val_data.resolve()}\n"
            "train: full/images/train\n"
            "val: full/images/val\n"
            "names:\n  0: pepper\n  1: peduncle\n  2: stem\n"
        )
        print(f"on {args.val_data}:")
        report(model, held_out, args.imgsz)

    exported = pathlib.Path(model.export(format="onnx", imgsz=args.imgsz, opset=18, dynamic=False, simplify=True))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(exported, args.out)
    print(f"exported {args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")
    return 0


def train(model, args, spec: pathlib.Path) -> None:
    """Trains `model` on the dataset `spec` names, as `args` say."""
    # Continuing from weights: a small, fixed learning rate with no warm-up keeps what was learnt.
    tuning = {"lr0": args.lr0, "lrf": 1.0, "warmup_epochs": 0, "optimizer": "AdamW"} if args.lr0 else {}
    model.train(
        **tuning,
        data=str(spec),
        epochs=args.epochs,
        imgsz=args.imgsz,
        batch=args.batch,
        device="cpu",
        workers=2,
        # From scratch unless --weights: ultralytics re-initialises the weights when this is False.
        pretrained=bool(args.weights),
        amp=False,
        plots=False,
        project=str(args.project.resolve()),
        name="train",
        exist_ok=True,
        seed=0,
        deterministic=True,
        verbose=False,
    )


def report(model, spec: pathlib.Path, imgsz: int) -> None:
    """Prints mask mAP50 per class on the validation frames of the dataset `spec` names."""
    metrics = model.val(data=str(spec), imgsz=imgsz, device="cpu", plots=False, verbose=False)
    names = model.names
    for i, ap50 in enumerate(metrics.seg.ap50):
        print(f"mask mAP50 {names[metrics.seg.ap_class_index[i]]}: {ap50:.3f}")
    print(f"mask mAP50-95 (all): {metrics.seg.map:.3f}")


if __name__ == "__main__":
    sys.exit(main())
