#!/usr/bin/env bash
# The real thing, end to end: a momaviz dataset -> `momaviz export yolo` -> a short Ultralytics
# `yolo segment train` -> `yolo segment val save_json=True` on the four evaluation splits ->
# `momaviz eval` on the predictions.json files as Ultralytics wrote them -> `momaviz tables` with
# that row beside a light MAD-Net trained on the same data. Also scores one split with pycocotools
# (IoU 0.5, every detection) to show `eval --protocol coco` gives the same AP50.
#
# Ultralytics lives in a venv of its own (.venv-ultralytics): it pulls opencv-python, which clashes
# with momaviz's opencv-python-headless. It is not a test dependency.
#
# usage: scripts/ultralytics_e2e.sh [WORK=yolo-e2e] [EPOCHS=30] [MADNET_MINUTES=3]
# (from scratch on 160 CPU images, fewer than ~20 epochs leave every detection below score 0.5)
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-yolo-e2e}
EPOCHS=${2:-30}
MINUTES=${3:-3}
CAT=objects
UV=.venv-ultralytics
MV=.venv/bin
[ -x "$MV/momaviz" ] || make .venv/.momaviz-installed
if [ ! -x "$UV/bin/yolo" ]; then
  python3.11 -m venv "$UV"
  "$UV/bin/pip" install -q "torch==2.14.1" "torchvision==0.29.1" "ultralytics>=8.4,<8.5"
fi
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)
export YOLO_CONFIG_DIR="$WORK/yolo-config" YOLO_OFFLINE=1
t0=$(date +%s)

[ -d "$WORK/data" ] || "$MV/momaviz" synth "$WORK/data" --preset mini --seed 0
"$MV/momaviz" export yolo "$WORK/data" "$WORK/yolo" --category $CAT --overwrite

# train from scratch (no weights to download), on the CPU, without plots (they fetch a font)
"$UV/bin/yolo" segment train data="$WORK/yolo/data.yaml" model=yolo11n-seg.yaml pretrained=False \
  epochs="$EPOCHS" imgsz=320 batch=16 device=cpu workers=0 plots=False amp=False seed=0 deterministic=True \
  project="$WORK/runs" name=train exist_ok=True
BEST="$WORK/runs/train/weights/best.pt"

rm -rf "$WORK/pred"
for s in val-s1 val-s2 test-s test-i; do
  "$UV/bin/yolo" segment val data="$WORK/yolo/$s.yaml" model="$BEST" imgsz=320 device=cpu workers=0 \
    plots=False save_json=True project="$WORK/runs" name="val-$s" exist_ok=True | tee "$WORK/val-$s.log"
  mkdir -p "$WORK/pred/$s"
  cp "$WORK/runs/val-$s/predictions.json" "$WORK/pred/$s/$CAT.json"   # as Ultralytics wrote it
done

mkdir -p "$WORK/results"
"$MV/momaviz" eval "$WORK/data" --predictions "$WORK/pred" --category $CAT --name "YOLO11n-seg (Ultralytics)" \
  -o "$WORK/results/yolo.json" --rrd "$WORK/yolo.rrd"
"$MV/momaviz" eval "$WORK/data" --predictions "$WORK/pred" --category $CAT --split val-s1 --protocol coco \
  --name yolo-coco -o "$WORK/yolo-coco.json" > /dev/null

# pycocotools on the same Val-S1 file: AP at IoU 0.5 per class, every detection (COCO's protocol)
"$MV/python" scripts/coco_reference.py "$WORK/data/val-s1/annotations/$CAT.json" "$WORK/pred/val-s1/$CAT.json" \
  > "$WORK/pycocotools-val-s1.json"
"$MV/python" - "$WORK" "$CAT" <<'EOF2'
import json, sys
from pathlib import Path
w, cat = Path(sys.argv[1]), sys.argv[2]
ref = json.loads((w / "pycocotools-val-s1.json").read_text())
block = json.loads((w / "yolo-coco.json").read_text())["splits"]["val-s1"][cat]
for t in ("bbox", "segm"):
    mine = list(block[t]["ap"].values())
    worst = max(abs(a - b) for a, b in zip(mine, ref[t]))
    print(f"Val-S1 {t} AP50 per class: momaviz {[round(a, 4) for a in mine]}  "
          f"pycocotools {[round(b, 4) for b in ref[t]]}  largest difference {worst:.1e}")
print(f"{len(json.loads((w / 'pred/val-s1' / f'{cat}.json').read_text()))} Val-S1 detections in Ultralytics' predictions.json")
EOF2

# a MAD-Net on the same data, for the row beside it
[ -f "$WORK/madnet.pt" ] || "$MV/momaviz" train "$WORK/data" --backbone mobilenet_v3_large --min-size 180 --max-size 320 \
  --batch-size 4 --epochs 100 --optimizer adamw --lr 3e-3 --weight-decay 0.05 --schedule cosine \
  --minutes "$MINUTES" --workers 0 -o "$WORK/madnet.pt"
"$MV/momaviz" eval "$WORK/data" --checkpoint "$WORK/madnet.pt" --name "MAD-Net (light)" -o "$WORK/results/madnet.json" > /dev/null
"$MV/momaviz" tables "$WORK/results/yolo.json" "$WORK/results/madnet.json" --reference thesis -o "$WORK/tables.md"
sed -n '/Table 4.1/,/Table 4.2/p' "$WORK/tables.md" | head -16
echo "done in $(( $(date +%s) - t0 )) s; tables in $WORK/tables.md, recording $WORK/yolo.rrd"
