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
"""

import argparse
import os
import pathlib
import shutil
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", required=True, type=pathlib.Path, help="output folder of `vader sim dataset`")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--imgsz", type=int, default=320)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--weights", default=None, help="start from these weights (.pt) instead of scratch")
    parser.add_argument("--lr0", type=float, default=None, help="initial learning rate (fine-tuning: 0.001)")
    parser.add_argument("--project", type=pathlib.Path, default=pathlib.Path("runs/vader-seg"))
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path(__file__).with_name("pepper_seg.onnx"))
    args = parser.parse_args()

    # Offline and quiet: no downloads, settings kept next to the run.
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_CONFIG_DIR", str(args.project / "config"))
    from ultralytics import YOLO  # imported late so the environment above applies

    data = args.data.resolve()
    for layout in ("full", "fine"):
        if not (data / layout / "images" / "train").is_dir():
            print(f"error: {data / layout} is not a dataset layout; run `vader sim dataset --out {data}` first", file=sys.stderr)
            return 1
    spec = args.project / "data.yaml"
    spec.parent.mkdir(parents=True, exist_ok=True)
    spec.write_text(
        "# full frames and fruit crops, all three classes\n"
        f"path: {data}\n"
        "train: [full/images/train, fine/images/train]\n"
        "val: full/images/val\n"
        "names:\n  0: pepper\n  1: peduncle\n  2: stem\n"
    )

    model = YOLO(args.weights or "yolo11n-seg.yaml")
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
    metrics = model.val(data=str(spec), imgsz=args.imgsz, device="cpu", plots=False, verbose=False)
    names = model.names
    for i, ap50 in enumerate(metrics.seg.ap50):
        print(f"mask mAP50 {names[metrics.seg.ap_class_index[i]]}: {ap50:.3f}")
    print(f"mask mAP50-95 (all): {metrics.seg.map:.3f}")

    exported = pathlib.Path(model.export(format="onnx", imgsz=args.imgsz, opset=18, dynamic=False, simplify=True))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(exported, args.out)
    print(f"exported {args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
