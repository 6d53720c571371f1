"""`tdatrack mine`: prompt-driven object mining of unlabelled (night) videos into training data."""

from __future__ import annotations

from ..errors import TdaError


def register(sub) -> None:
    p = sub.add_parser(
        "mine", help="mine training trajectories from unlabelled videos with a text prompt",
        description="Detect the objects a text prompt names in every frame, associate the detections into "
                    "trajectories, and write MOT tracks, 511-px training crops with their train.json index, and "
                    "a report with a contact sheet per video. Resumable: run the same command again after an "
                    "interruption. --shard K/N splits the videos over N machines; the last shard to finish (or "
                    "`tdatrack mine --merge --out DIR`) writes train.json.")
    p.add_argument("--videos", nargs="+", metavar="PATH",
                   help="video files, frame folders, or folders of those (e.g. NAT2021/train_clip)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--prompt", default=None,
                   help="'.'-separated phrases (default: the paper's "
                        "'pedestrian.vehicle.bicycle.motorbike.bus.truck.boat')")
    p.add_argument("--detector", default="grounding-dino",
                   choices=["grounding-dino", "owlv2", "yolox", "precomputed", "simulated"],
                   help="grounding-dino (the paper's), owlv2, yolox (offline ONNX, closed-set; the prompt is mapped "
                        "onto its classes), precomputed (--detections DIR), simulated (--gt ROOT: the ground truth "
                        "through a night-detector failure model, for synthetic data and experiments)")
    p.add_argument("--weights", help="grounding-dino/owlv2: a local model folder or a hub name (default: the hub "
                                     "model, needs a connection once); yolox: the .onnx file or its folder")
    p.add_argument("--detections", help="precomputed: DIR/<video>/<frame>.txt with x1,y1,x2,y2,score,class lines")
    p.add_argument("--gt", help="simulated: a benchmark folder (e.g. tdatrack synth's night/) whose ground truth "
                                "is turned into detections")
    p.add_argument("--sim-seed", type=int, default=0, help="simulated: the failure model's seed (default 0)")
    p.add_argument("--class-names", help="yolox: one class name per line (default: coco.names beside the model, "
                                         "else COCO-80)")
    p.add_argument("--box-threshold", type=float, help="detection score threshold (paper: 0.01; yolox: 0.05)")
    p.add_argument("--text-threshold", type=float, help="Grounding DINO phrase threshold (paper: 0.01)")
    p.add_argument("--nms-iou", type=float, help="class-agnostic NMS IoU (paper: 0.7; yolox: 0.45)")
    p.add_argument("--tiles", type=int, default=1, choices=[1, 2, 3],
                   help="yolox: also detect on a KxK grid of overlapping tiles, for small far objects (K+1 "
                        "squared-ish times slower; default 1: the whole frame only)")
    p.add_argument("--association", default="offline", choices=["offline", "tdatrack", "full-lk", "fast", "official"],
                   help="offline (the default): the whole video at once — tracklets born from runs of consistent "
                        "detections however low their scores, crossings decided by the whole approach and "
                        "departure, tracklets linked across gaps by motion and appearance, kept by a confidence "
                        "of the whole track, gaps tracked forwards and backwards (--gapfill); train.json and the "
                        "crops keep only trusted frames. The online ones: "
                        "tdatrack: Kalman + LK points + camera motion + post-processing (LK on 160-px frames); "
                        "full-lk: the same with the LK pass at 640 px, 15x15 windows, every point checked "
                        "forward-backward (the shipped models' mining; slower); fast: without the LK points "
                        "and camera motion; official: the reference recipe (IoU ByteTrack, Kalman unused, "
                        "no post-processing)")
    p.add_argument("--gapfill", default="ncc", choices=["ncc", "kcf", "csrt", "mil", "nanotrack", "nanotrack-cv", "none"],
                   help="--association offline: the single-object tracker that follows objects across missed "
                        "detections, forwards and backwards (ncc: template matching, no model, the fastest; kcf, "
                        "csrt, mil: OpenCV's; nanotrack: the project's NanoTracker on NanoTrack's ONNX files, "
                        "nanotrack-cv: OpenCV's on the same files; none: gaps interpolated and left out of "
                        "training)")
    p.add_argument("--gapfill-model", metavar="DIR",
                   help="NanoTrack's ONNX files for --gapfill (default: $TDATRACK_SHARED/models/nanotrack-v2 "
                        "when present)")
    p.add_argument("--min-length", type=int, default=10, help="shortest trajectory kept, in frames (default 10)")
    p.add_argument("--max-gap", type=int, default=60,
                   help="longest gap inside a trajectory that is interpolated, in frames (default 60)")
    p.add_argument("--link-gap", type=int, default=90,
                   help="--association offline: longest gap between two tracklets linked into one trajectory, "
                        "in frames (default 90; gaps over --max-gap stay holes)")
    p.add_argument("--extrapolate", type=int, default=10,
                   help="frames each trajectory end may grow by at constant velocity where the detector "
                        "missed them (default 10; 0: off)")
    p.add_argument("--legacy-post", action="store_true",
                   help="post-processing as the shipped models were mined: gaps interpolated, ends extrapolated "
                        "and tracks smoothed in image coordinates instead of camera-stabilised ones, tracklets "
                        "linked with the narrower gate they were mined with")
    p.add_argument("--no-crops", action="store_true", help="tracks, index and report only")
    p.add_argument("--save-detections", action="store_true",
                   help="also write OUT/detections/<video>/<frame>.txt (re-associate later with --detector precomputed)")
    p.add_argument("--workers", type=int, default=1, help="videos mined in parallel processes (default 1)")
    p.add_argument("--shard", metavar="K/N", help="mine only shard K of N (0 <= K < N) of the sorted videos")
    p.add_argument("--merge", action="store_true", help="merge the finished videos in --out into train.json and the "
                                                        "report, then stop")
    p.add_argument("--overwrite", action="store_true", help="discard what --out holds and start again")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: cuda when available)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from ..mining.mine import MineOptions, discover_videos, finalize, mine, parse_shard

    if args.merge:
        report = finalize(args.out)
        print(f"merged {report['videos']} videos into {args.out}/train.json: {report['trajectories']} trajectories"
              + (f"; missing shards {report['missing_shards']}" if report["missing_shards"] else ""))
        return 0
    if not args.videos:
        raise TdaError("give --videos DIR|FILES (or --merge)")
    if args.workers < 1:
        raise TdaError(f"--workers must be at least 1, got {args.workers}")
    if args.min_length < 1:
        raise TdaError(f"--min-length must be at least 1, got {args.min_length}")
    for name in ("max_gap", "link_gap", "extrapolate"):
        if getattr(args, name) < 0:
            raise TdaError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(args, name)}")
    for name in ("box_threshold", "text_threshold", "nms_iou"):
        v = getattr(args, name)
        if v is not None and not 0 <= v <= 1:
            raise TdaError(f"--{name.replace('_', '-')} must be between 0 and 1, got {v}")
    if args.detector == "precomputed" and not args.detections:
        raise TdaError("--detector precomputed needs --detections DIR")
    if args.detector == "simulated" and not args.gt:
        raise TdaError("--detector simulated needs --gt ROOT (a benchmark with ground truth)")
    if args.detector == "yolox" and not args.weights:
        raise TdaError("--detector yolox needs --weights MODEL.onnx")
    if args.prompt is not None and not args.prompt.strip():
        raise TdaError("--prompt is empty: give at least one phrase, e.g. --prompt 'person.car'")
    gapfill_model = args.gapfill_model
    if args.association == "offline" and args.gapfill.startswith("nanotrack") and gapfill_model is None:
        import os
        from pathlib import Path

        shared = os.environ.get("TDATRACK_SHARED")
        found = Path(shared) / "models" / "nanotrack-v2" if shared else None
        if found is None or not found.is_dir():
            raise TdaError(f"--gapfill {args.gapfill} needs --gapfill-model DIR (NanoTrack's ONNX files)")
        gapfill_model = str(found)
    shard = parse_shard(args.shard)
    videos = discover_videos(args.videos)
    opts = MineOptions(prompt=args.prompt, detector=args.detector, weights=args.weights, detections=args.detections,
                       class_names=args.class_names, device=args.device, box_threshold=args.box_threshold,
                       text_threshold=args.text_threshold, nms_iou=args.nms_iou, tiles=args.tiles,
                       association=args.association,
                       min_length=args.min_length, max_gap=args.max_gap, link_gap=args.link_gap,
                       extrapolate=args.extrapolate,
                       legacy_post=args.legacy_post, crops=not args.no_crops, save_detections=args.save_detections,
                       gt=args.gt, sim_seed=args.sim_seed, gapfill=args.gapfill, gapfill_model=gapfill_model)
    res = mine(videos, args.out, opts, shard=shard, workers=args.workers, overwrite=args.overwrite,
               progress=not args.quiet)
    where = f"shard {shard[0]}/{shard[1]}: " if shard else ""
    print(f"{where}mined {len(res.done)} video(s), {len(res.skipped)} already done, {len(res.failed)} failed"
          + (f"; wrote {args.out}/train.json and {args.out}/report.md" if res.merged else
             "; train.json is written when all shards are done (or run tdatrack mine --merge --out DIR)"))
    for name, err in sorted(res.failed.items()):
        print(f"failed: {name}: {err}", file=sys.stderr)
    return 1 if res.failed else 0
