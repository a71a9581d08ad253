"""The demo's report: tables next to the source document's numbers, plots, timings."""

from __future__ import annotations

from pathlib import Path

from roadsight import __version__
from roadsight.demo import stages_video
from roadsight.demo.runner import StageOutcome
from roadsight.demo.stages_carracing import report_section as _carracing
from roadsight.report.html import Report, machine_description

AP_HEADER = ["class", "AP|R40 Easy", "Mod", "Hard", "AP|R11 Easy", "Mod", "Hard"]


def _simulated_detector(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("KITTI 2D evaluation of a simulated detector")
    report.text(f"Noisy detections made from the labels of {summary['val_frames']} validation "
                "frames (misses grow with smallness, occlusion and truncation; box jitter; "
                "Van/Car and Person_sitting/Pedestrian confusions; false positives), scored "
                "with roadsight's implementation of the official KITTI devkit. These numbers "
                "measure the noise model, not a network: they show the evaluator end to end.")
    report.table(AP_HEADER, summary["rows"], caption="AP in percent; AP|R40 is official")
    for plot in summary["plots"]:
        report.image(plot, alt=f"precision-recall curve {Path(plot).stem}")


def _detector_train(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Still-image detector: training")
    report.text(f"Preset {summary['preset']} ({summary['backbone']} backbone, input "
                f"{summary['input_size'][0]}x{summary['input_size'][1]}), trained from "
                f"scratch for {summary['steps']} steps on the synthetic train split with the "
                "shared training loop (no ImageNet weights offline).")


def _detector_eval(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Still-image detector: KITTI evaluation (Table 3.1 style)")
    report.text(f"{summary['val_frames']} synthetic validation frames at {summary['input']}; "
                "official KITTI 2D protocol (Car IoU 0.7, Pedestrian/Cyclist 0.5).")
    report.table(AP_HEADER, summary["rows"], caption="AP in percent; AP|R40 is official")
    report.text("Source document, Table 3.1 (real KITTI, 11-point AP, their own 70/30 split, "
                "ImageNet-pretrained, 50k steps on a Titan Xp): SqueezeNet V1 mAP 78.2 at "
                "56.3 FPS; SqueezeNet V2 82.3 at 33.2 FPS. Not comparable: ours trains from "
                "scratch for minutes on 2 CPU cores on synthetic images, and is timed on a CPU.",
                note=True)
    parity = summary["parity"]
    report.table(["runtime", "FPS (this CPU)", "mAP|R40"], [
        ["PyTorch (eager)", summary["fps_torch"], summary["map_r40"]],
        ["ONNX Runtime", summary["fps_onnx"], summary["onnx_map_r40"]]],
        caption=f"{summary['parameters_m']:.2f} M parameters, {summary['size_mb']:.1f} MB")
    report.text(f"ONNX parity on {parity['images']} images: same detections "
                f"{parity['same_detections']}, largest box difference "
                f"{parity['max_box_diff_px']:.2e} px, largest score difference "
                f"{parity['max_score_diff']:.2e}.")
    for plot in summary["plots"]:
        report.image(plot, alt=f"precision-recall curve {Path(plot).stem}")
    for sample in summary["samples"]:
        report.image(sample, alt=f"detections on {Path(sample).stem}")
    _detector_real(report, summary.get("real"))


def _detector_real(report: Report, real: dict | None) -> None:
    """The same detector on real KITTI frames: the gap the synthetic world leaves."""
    report.heading("Still-image detector on real KITTI frames")
    if not real:
        report.text("No real KITTI frames found (set ROADSIGHT_REAL_KITTI to labelled KITTI "
                    "object roots to score them).", note=True)
        return
    counts = "; ".join(f"{name} {'/'.join(map(str, n))}" for name, n in real["n_gt"].items())
    report.text(f"{real['frames']} real KITTI frames ({', '.join(real['roots'])}), never "
                f"trained on, pooled into one evaluation. Objects per cell (Easy/Moderate/"
                f"Hard): {counts}; with n objects in a cell AP|R40 is at most 100(n-1)/40 "
                "for n <= 40. A detector trained on the synthetic world alone finds little "
                "here; `roadsight detect train --config kitti-fewshot-cpu --data ROOT` adds "
                "a few labelled real frames (README, \"Real frames\").")
    report.table(AP_HEADER, real["rows"], caption="AP in percent on real frames")
    report.image(real["sample"], alt="detections on a real KITTI frame (score >= 0.3)")


def _synth_object(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Synthetic world: KITTI object data")
    per_frame = ", ".join(f"{k} {v:.2f}" for k, v in summary["per_frame"].items())
    report.text(f"{summary['frames']} frames rendered at {summary['size']}. Objects per frame: "
                f"{per_frame} (KITTI has Car 3.8, Pedestrian 0.6, Cyclist 0.22, DontCare 1.5).")
    report.image(outcome.folder / "preview.png", alt="contact sheet of synthetic frames")


def _synth_steering(report: Report, outcome: StageOutcome) -> None:
    report.heading("Synthetic world: a Udacity-format drive")
    report.text(f"{outcome.summary['frames']} rows (centre, left and right 320x160 cameras), "
                "steered by a lane-following controller with drift-and-recover episodes.")
    report.image(outcome.folder / "preview.png", alt="frames of the synthetic drive")


def _steering_table(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    zero = summary["zero"]
    report.heading("End-to-end steering: Table 5.1 style")
    report.text(f"Open loop on the last {summary['frames']} frames (held out), steering in "
                f"{summary['unit']}. Always-0 predictor: MAE {zero[0]:.4f}, Std {zero[1]:.4f}, "
                f"RMSE {zero[2]:.4f}.")
    report.table(["architecture", "MAE", "Std", "RMSE", "document MAE", "document Std"],
                 [[r[0], round(r[1], 4), round(r[2], 4), round(r[3], 4), r[4], r[5]]
                  for r in summary["rows"]])
    report.text("The document's numbers are for the Udacity simulator's track 1 (6428 frames, "
                "said to be radians); ours are a short CPU run on synthetic data in the "
                "simulator's normalized unit: compare the ordering, not the values.", note=True)


def _lane_keeping(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Closed loop: lane keeping on unseen synthetic roads")
    report.text(f"Roads (seeds) {summary['seeds']}, {summary['steps']} steps of 0.1 s each; a "
                "departure resets the car onto the lane centre and counts.")
    report.table(["driver", "roads", "km", "departures per km", "mean |offset| (m)"],
                 [[r[0], r[1], r[2], round(r[3], 2), round(r[4], 3)] for r in summary["rows"]])


def _synth_tracking(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Synthetic world: KITTI tracking sequences")
    report.text(f"{sum(len(v) for v in summary['split'].values())} sequences of "
                f"{summary['frames']} frames; split {summary['split']}.")
    report.image(outcome.folder / "preview.png", alt="frames of synthetic sequences")


def _tracking(report: Report, outcome: StageOutcome) -> None:
    summary = outcome.summary
    report.heading("Video: per-frame AP on the tracking validation frames (Table 4.1 style)")
    report.text(f"Base = the still-image detector alone on every frame of the val sequences "
                f"{summary['sequences']}; {summary['note']}.")
    report.table(AP_HEADER, summary["ap_rows"], caption="Base row, AP in percent")
    report.text("Source document, Table 4.1 (VGG16, real KITTI): Base 85.6, D 86.7, F 88.5, "
                "F&D 89.3 mAP. The LSTM variants are compared in the previous section.",
                note=True)
    report.heading("Multi-object tracking: SORT vs ours (TrackEval, KITTI 2D)")
    report.text(f"Both trackers on the same detections: the detector alone, the temporal "
                f"detector ({summary['temporal']}) trained in the previous section, and the "
                f"labels with misses, jitter and false positives. SORT follows its reference "
                f"implementation (a track survives one missed frame).")
    report.table(["detections", "tracker", "class", "HOTA", "DetA", "AssA", "MOTA", "IDSW",
                  "IDF1"], summary["tracking_rows"])
    report.text("Published reference (real KITTI, strong detections): OC-SORT Car HOTA 76.5 / "
                "MOTA 90.3, Pedestrian 54.7 / 65.1.", note=True)
    report.image(summary["clip"], alt=f"our tracker on the {summary['temporal']} detections")
    report.text(f"The clip: our tracker on the {summary['temporal']} detector's output "
                f"(not on labels), ids and trails drawn.", note=True)


SECTIONS = {"synth-object": _synth_object, "simulated-detector": _simulated_detector,
            "detector-train": _detector_train, "detector-eval": _detector_eval,
            "synth-steering": _synth_steering, "steering-table": _steering_table,
            "lane-keeping": _lane_keeping, "synth-tracking": _synth_tracking,
            "tracking": _tracking, "video-lstm": stages_video.report_section,
            "carracing": _carracing}


def write_report(path: Path, outcomes: list[StageOutcome], budget: str, seed: int,
                 wall_s: float) -> Path:
    """Write the self-contained HTML report of a demo run."""
    report = Report(f"roadsight {__version__} demo report")
    report.text(f"Budget {budget}, seed {seed}. Everything below was produced by this run on "
                "the synthetic world; the source document's numbers are quoted where a "
                "table has a counterpart.")
    for outcome in outcomes:
        SECTIONS[outcome.name](report, outcome)
    report.heading("Stages and wall time")
    rows = [[o.title, round(o.seconds, 1), "cached" if o.cached else "ran"] for o in outcomes]
    rows.append(["whole demo (this invocation)", round(wall_s, 1), ""])
    report.table(["stage", "seconds", ""], rows)
    report.heading("Machine")
    report.table(["what", "value"], machine_description())
    report.write(path)
    return path
