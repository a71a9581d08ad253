"""``roadsight bench detect``: detector speed vs Ultralytics YOLO11n and torchvision SSDlite."""

from __future__ import annotations

import click

from roadsight.core.errors import RoadsightError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


@click.command(context_settings=CONTEXT)
@click.option("--presets", default="all", show_default=True,
              help="Comma-separated presets from configs/detect, or 'all' for every preset.")
@click.option("--repeats", type=click.IntRange(min=1), default=10, show_default=True,
              help="Timed runs per network and runtime (median reported), after 2 warm-ups.")
@click.option("--threads", type=click.IntRange(min=1), default=2, show_default=True,
              help="Threads for torch and for every onnxruntime session (intra-op), the same "
                   "for every row so the ratios compare like with like.")
@click.option("--int8/--no-int8", default=True, show_default=True,
              help="Also time static INT8 onnxruntime models of our presets.")
@click.option("--calib", type=click.Path(file_okay=False), default=None,
              help="Frames (KITTI root or image folder) to calibrate INT8 on; default: random "
                   "images (the timing does not depend on them).")
@click.option("--peers/--no-peers", default=True, show_default=True,
              help="Time Ultralytics YOLO11n (if installed: pip install -e .[bench]) and "
                   "torchvision SSDlite; YOLO11n's onnxruntime fp32 latency is the ratio unit.")
@click.option("--profile/--no-profile", default=True, show_default=True,
              help="Profile our fastest preset's fastest onnxruntime model per node "
                   "(onnxruntime's profiler) and print where its time goes.")
def command(presets: str, repeats: int, threads: int, int8: bool, calib: str | None,
            peers: bool, profile: bool) -> None:
    """Batch-1 latency at 1248×384 with random weights: every preset in eager PyTorch and ONNX
    Runtime (fp32, INT8) next to the peers, with ratios to YOLO11n's onnxruntime fp32."""
    import numpy as np

    from roadsight.detect.bench import format_profile, format_rows, machine, run_bench
    from roadsight.detect.config import PRESET_DIR

    names = (sorted(p.stem for p in PRESET_DIR.glob("*.yaml")) if presets == "all"
             else [p.strip() for p in presets.split(",") if p.strip()])
    if not names:
        raise RoadsightError(f"--presets: no preset named in {presets!r} (or 'all')")
    if calib:
        from roadsight.detect.predict import image_sources, read_any_image

        sources = image_sources(calib)
        frames = [read_any_image(p) for p in sources[::max(1, len(sources) // 16)][:16]]
    else:
        rng = np.random.default_rng(0)
        frames = [rng.integers(0, 256, size=(375, 1242, 3), dtype=np.uint8) for _ in range(4)]
    result = run_bench(names, repeats, int8, peers, frames,
                       lambda name: click.echo(f"timing {name} ...", err=True), threads=threads,
                       profile=profile)
    click.echo(f"machine: {machine(threads)}")
    click.echo(f"batch 1, input 1248x384, random weights, median of {repeats} runs; "
               "NMS not timed")
    click.echo(format_rows(result.rows))
    if result.profile:
        click.echo(format_profile(result))
