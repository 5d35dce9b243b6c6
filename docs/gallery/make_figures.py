"""Make the gallery's figures: run the demo and the samples at reduced resolution, keep small copies of their PNGs.

    python docs/gallery/make_figures.py [NAME ...]      # default: every sample below; needs the package installed

Each sample runs as ``python samples/NAME.py`` with ``THBCAD_QUICK=1`` in a temporary folder (the demo as
``thbcad demo``); every PNG it writes is scaled to at most 900 pixels wide, reduced to a 128-colour palette and
saved as ``docs/gallery/img/NAME[-k].png``. The samples that read G+Smo files find them in ``../shared/fixtures``
beside the checkout (or ``THBCAD_GISMO_DATA``); without them those samples are skipped. The figures are committed
(small) so that ``mkdocs build`` needs neither the samples' time nor their packages; run this script again after a
change that alters a picture. It prints one line per sample with its time and the files written.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IMG = Path(__file__).resolve().parent / "img"
WIDTH = 900
SAMPLES = ["demo", "cad_face", "fig5_thb_basis", "fig6_table1", "fig1_indiana", "fig2_jigsaw_methods",
           "fig10_puzzle_indirect", "fig11_austria", "fig3_heat_puzzle", "fig12_heat_linz", "bracket_heat"]


def shrink(src: Path, dst: Path) -> None:
    """``src`` scaled to at most WIDTH pixels wide, as a 128-colour palette PNG at ``dst``."""
    from PIL import Image

    img = Image.open(src).convert("RGB")
    if img.width > WIDTH:
        img = img.resize((WIDTH, round(img.height * WIDTH / img.width)), Image.LANCZOS)
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)


def run(name: str) -> list[Path]:
    """Run one sample in a temporary folder; return the small PNGs written into IMG."""
    env = {**os.environ, "THBCAD_QUICK": "1", "MPLBACKEND": "Agg"}
    with tempfile.TemporaryDirectory() as tmp:
        if name == "demo":
            cmd = [sys.executable, "-m", "thbcad", "demo", "out"]
        else:
            cmd = [sys.executable, str(ROOT / "samples" / f"{name}.py")]
        done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"{name}: exit {done.returncode}, skipped: {done.stderr.strip().splitlines()[-1:]}")
            return []
        pngs = sorted(Path(tmp).rglob("*.png"))
        out = []
        for k, png in enumerate(pngs):
            dst = IMG / (f"{name}.png" if len(pngs) == 1 else f"{name}-{k + 1}.png")
            shrink(png, dst)
            out.append(dst)
        return out


def main(names: list[str]) -> None:
    IMG.mkdir(exist_ok=True)
    for name in names or SAMPLES:
        t0 = time.perf_counter()
        files = run(name)
        sizes = ", ".join(f"{f.name} {f.stat().st_size // 1024} KiB" for f in files) or "no PNG"
        print(f"{name}: {time.perf_counter() - t0:.1f} s: {sizes}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
